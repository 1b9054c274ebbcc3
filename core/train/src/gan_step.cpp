#include "gan_step.hpp"

#include <sstream>

namespace behave::core {

std::string save_optimizer(torch::optim::Optimizer& opt) {
  torch::serialize::OutputArchive ar;
  opt.save(ar);
  std::ostringstream ss;
  ar.save_to(ss);
  return ss.str();
}

void load_optimizer(torch::optim::Optimizer& opt, const std::string& bytes) {
  torch::serialize::InputArchive ar;
  std::istringstream ss(bytes);
  ar.load_from(ss);
  opt.load(ar);
}

DiscriminatorSnapshot snapshot(torch::nn::Module& d, torch::optim::Optimizer& opt) {
  DiscriminatorSnapshot s;
  for (const auto& p : d.parameters()) s.parameters.push_back(p.detach().clone());
  for (const auto& b : d.buffers()) s.buffers.push_back(b.detach().clone());
  s.optimizer = save_optimizer(opt);
  return s;
}

void restore(torch::nn::Module& d, torch::optim::Optimizer& opt, const DiscriminatorSnapshot& s) {
  torch::NoGradGuard ng;
  auto ps = d.parameters();
  auto bs = d.buffers();
  for (std::size_t i = 0; i < ps.size(); ++i) ps[i].copy_(s.parameters[i]);
  for (std::size_t i = 0; i < bs.size(); ++i) bs[i].copy_(s.buffers[i]);
  load_optimizer(opt, s.optimizer);
}

bool identical(torch::nn::Module& d, torch::optim::Optimizer& opt, const DiscriminatorSnapshot& s, std::string* why) {
  auto fail = [&](const std::string& w) {
    if (why) *why = w;
    return false;
  };
  auto ps = d.parameters();
  auto bs = d.buffers();
  if (ps.size() != s.parameters.size() || bs.size() != s.buffers.size()) return fail("tensor counts differ");
  for (std::size_t i = 0; i < ps.size(); ++i)
    if (!torch::equal(ps[i], s.parameters[i])) return fail("parameter " + std::to_string(i) + " differs");
  for (std::size_t i = 0; i < bs.size(); ++i)
    if (!torch::equal(bs[i], s.buffers[i])) return fail("buffer " + std::to_string(i) + " differs");
  // Optimiser: compare the moments and step counts of every parameter's Adam state.
  torch::optim::Adam probe(d.parameters(), torch::optim::AdamOptions(1e-3));
  load_optimizer(probe, s.optimizer);
  for (const auto& p : d.parameters()) {
    const std::string key = c10::guts::to_string(p.unsafeGetTensorImpl());
    const auto& now = opt.state();
    const auto& then = probe.state();
    const auto a = now.find(key), b = then.find(key);
    if ((a == now.end()) != (b == then.end())) return fail("optimiser state present in only one");
    if (a == now.end()) continue;
    const auto& sa = static_cast<const torch::optim::AdamParamState&>(*a->second);
    const auto& sb = static_cast<const torch::optim::AdamParamState&>(*b->second);
    if (sa.step() != sb.step()) return fail("Adam step counts differ");
    if (!torch::equal(sa.exp_avg(), sb.exp_avg()) || !torch::equal(sa.exp_avg_sq(), sb.exp_avg_sq()))
      return fail("Adam moments differ");
  }
  return true;
}

std::array<torch::Tensor, 3> group_mse(const torch::Tensor& pred, const torch::Tensor& target) {
  return {torch::mse_loss(pred.slice(1, 0, 8), target.slice(1, 0, 8)),
          torch::mse_loss(pred.slice(1, 8, 11), target.slice(1, 8, 11)),
          torch::mse_loss(pred.slice(1, 11, 28), target.slice(1, 11, 28))};
}

namespace {
// Per-channel standard deviation over batch and time; the epsilon keeps the gradient finite
// for a constant channel.
torch::Tensor channel_std(const torch::Tensor& t) {
  return torch::sqrt(t.var(torch::IntArrayRef{0, 2}, /*unbiased=*/false) + 1e-8);
}
}  // namespace

torch::Tensor moment_loss(const torch::Tensor& pred, const torch::Tensor& target) {
  const auto T = pred.size(2);
  const auto dp = pred.slice(2, 1, T) - pred.slice(2, 0, T - 1);
  const auto dy = target.slice(2, 1, T) - target.slice(2, 0, T - 1);
  const auto per_channel = (channel_std(pred) - channel_std(target)).pow(2) + (channel_std(dp) - channel_std(dy)).pow(2);
  return per_channel.slice(0, 0, 8).mean() + per_channel.slice(0, 8, 11).mean() + per_channel.slice(0, 11, 28).mean();
}

StepRunner::StepRunner(StepConfig cfg, std::shared_ptr<nets::Generator> g, std::shared_ptr<nets::Discriminator> d,
                       torch::optim::Adam* opt_g, torch::optim::Adam* opt_d)
    : cfg_(cfg), g_(std::move(g)), d_(std::move(d)), opt_g_(opt_g), opt_d_(opt_d) {}

torch::Tensor StepRunner::draw_noise(int batch, Rng& rng) const {
  const int nz = g_->noise_size();
  if (nz == 0) return {};
  auto z = torch::empty({batch, nz});
  auto acc = z.accessor<float, 2>();
  for (int b = 0; b < batch; ++b)
    for (int k = 0; k < nz; ++k) acc[b][k] = static_cast<float>(rng.normal());
  return z;
}

torch::Tensor StepRunner::d_loss(const torch::Tensor& x, const torch::Tensor& y, const torch::Tensor& fake) {
  const auto real_logits = d_->forward(y, x);
  const auto fake_logits = d_->forward(fake, x);
  return torch::binary_cross_entropy_with_logits(real_logits, torch::ones_like(real_logits)) +
         torch::binary_cross_entropy_with_logits(fake_logits, torch::zeros_like(fake_logits));
}

StepLosses StepRunner::step(const torch::Tensor& x, const torch::Tensor& y, Rng& noise) {
  StepLosses out;
  const int batch = static_cast<int>(x.size(0));
  const bool adversarial = cfg_.kind != ModelKind::ed && d_;
  auto fake = g_->forward(x, draw_noise(batch, noise));

  if (adversarial) {
    // 1. The persistent D step (§6.1): real → 1, detached fake → 0.
    opt_d_->zero_grad();
    const auto ld = d_loss(x, y, fake.detach());
    ld.backward();
    opt_d_->step();
    out.d = ld.item<double>();
    if (after_d_step) after_d_step();
  }

  // 2–5. Unrolled GAN (§6.3): snapshot, k more D steps on the same real batch with fresh
  // detached fakes, G's loss against D_k (first order), restore.
  DiscriminatorSnapshot snap;
  const bool unrolled = adversarial && cfg_.unroll > 0;
  if (unrolled) {
    snap = snapshot(*d_, *opt_d_);
    for (int k = 0; k < cfg_.unroll; ++k) {
      torch::Tensor f;
      {
        torch::NoGradGuard ng;
        f = cfg_.kind == ModelKind::cgan ? g_->forward(x, draw_noise(batch, noise)) : fake.detach();
      }
      opt_d_->zero_grad();
      d_loss(x, y, f).backward();
      opt_d_->step();
    }
  }

  opt_g_->zero_grad();
  const auto mse = group_mse(fake, y);
  torch::Tensor lg;
  auto mse_sum = mse[0] + mse[1] + mse[2];
  if (cfg_.moment_weight > 0 && cfg_.kind != ModelKind::cgan) {
    // On the same output as the other terms. With dropout, part of that output's spread is
    // dropout noise, which is gone at inference: train with dropout 0 (TrainOptions).
    const auto mom = moment_loss(fake, y);
    out.moment = mom.item<double>();
    mse_sum = mse_sum + cfg_.moment_weight * mom;
  }
  if (cfg_.kind == ModelKind::ed) {
    lg = mse_sum;
  } else {
    const auto logits = d_->forward(fake, x);
    const auto adv = torch::binary_cross_entropy_with_logits(logits, torch::ones_like(logits));
    lg = cfg_.kind == ModelKind::aed ? mse_sum + cfg_.adv_weight * adv
                                     : adv + (cfg_.cgan_l2_weight > 0 ? cfg_.cgan_l2_weight * mse_sum : torch::zeros_like(adv));
  }
  lg.backward();
  opt_g_->step();
  if (adversarial) opt_d_->zero_grad();  // G's backward also reached D's parameters
  if (unrolled) restore(*d_, *opt_d_, snap);

  out.g = lg.item<double>();
  out.mse_gaze = mse[0].item<double>();
  out.mse_head = mse[1].item<double>();
  out.mse_au = mse[2].item<double>();
  return out;
}

}  // namespace behave::core
