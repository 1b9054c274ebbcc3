// One training iteration of AED / ED / CGAN (model.md §6.1, §6.3), separated from the
// epoch loop so that tests can drive it. Internal to core/.
#pragma once

#include <torch/torch.h>

#include <functional>
#include <memory>
#include <string>

#include "behave/core/architecture.hpp"
#include "behave/core/rng.hpp"
#include "nets.hpp"

namespace behave::core {

// Deep copy of a discriminator and its Adam state (model.md §6.3 step 2).
struct DiscriminatorSnapshot {
  std::vector<torch::Tensor> parameters, buffers;
  std::string optimizer;  // an in-memory archive of the optimiser
};
DiscriminatorSnapshot snapshot(torch::nn::Module& d, torch::optim::Optimizer& opt);
void restore(torch::nn::Module& d, torch::optim::Optimizer& opt, const DiscriminatorSnapshot& s);
// Bit-identical parameters, buffers and optimiser moments/steps.
bool identical(torch::nn::Module& d, torch::optim::Optimizer& opt, const DiscriminatorSnapshot& s, std::string* why = nullptr);

std::string save_optimizer(torch::optim::Optimizer& opt);
void load_optimizer(torch::optim::Optimizer& opt, const std::string& bytes);

struct StepLosses {
  double g = 0, d = 0, mse_gaze = 0, mse_head = 0, mse_au = 0;
  double moment = 0;  // the std-matching term before its weight (0 when the weight is 0)
};

struct StepConfig {
  ModelKind kind = ModelKind::aed;
  double adv_weight = 0.1;
  double cgan_l2_weight = 0.0;
  double moment_weight = 0.0;  // AED / ED: weight of moment_loss (0: the paper's losses)
  int unroll = 0;
};

class StepRunner {
 public:
  StepRunner(StepConfig cfg, std::shared_ptr<nets::Generator> g, std::shared_ptr<nets::Discriminator> d,
             torch::optim::Adam* opt_g, torch::optim::Adam* opt_d);
  // x: (B, 27, T) normalised speech; y: (B, 28, T) normalised targets. `noise` draws z.
  StepLosses step(const torch::Tensor& x, const torch::Tensor& y, Rng& noise);
  // Test hook: called right after the persistent D update (step 1 of §6.3).
  std::function<void()> after_d_step;

 private:
  torch::Tensor draw_noise(int batch, Rng& rng) const;
  torch::Tensor d_loss(const torch::Tensor& x, const torch::Tensor& y, const torch::Tensor& fake);
  StepConfig cfg_;
  std::shared_ptr<nets::Generator> g_;
  std::shared_ptr<nets::Discriminator> d_;
  torch::optim::Adam* opt_g_;
  torch::optim::Adam* opt_d_;
};

// MSE of each group (gaze 0–7, head 8–10, AU 11–27) of (B, 28, T) tensors.
std::array<torch::Tensor, 3> group_mse(const torch::Tensor& pred, const torch::Tensor& target);

// Std matching of (B, 28, T) tensors, grouped like group_mse: for every channel, the squared
// difference of the standard deviations pooled over batch and time, plus the same for the
// frame-to-frame differences (velocity); averaged within each group, summed over the groups.
// Zero when every channel's spread and velocity spread match, whatever the timing.
torch::Tensor moment_loss(const torch::Tensor& pred, const torch::Tensor& target);

}  // namespace behave::core
