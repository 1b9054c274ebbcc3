// The paper's networks (model.md §2–§5) as LibTorch modules. See nets.hpp.
#include "nets.hpp"

#include <stdexcept>
#include <string>

namespace behave::core::nets {

namespace {

namespace F = torch::nn::functional;

void require(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument(what);
}

std::string shape_of(const torch::Tensor& t) {
  if (!t.defined()) return "undefined";
  std::string s = "(";
  for (std::int64_t i = 0; i < t.dim(); ++i) s += (i ? ", " : "") + std::to_string(t.size(i));
  return s + ")";
}

// (B, channels, T) with T ≥ min_frames, or an error naming the argument.
void check_btc(const torch::Tensor& t, const char* name, std::int64_t channels, std::int64_t min_frames) {
  require(t.defined() && t.dim() == 3 && t.size(1) == channels && t.size(2) >= min_frames,
          std::string("nets: ") + name + " must be (B, " + std::to_string(channels) + ", T ≥ " +
              std::to_string(min_frames) + "), got " + shape_of(t));
}

torch::nn::Conv1d conv(int cin, int cout, int k, bool bias) {
  return torch::nn::Conv1d(torch::nn::Conv1dOptions(cin, cout, k).padding(k / 2).bias(bias));
}

// DoubleConv(cin, cout, mid) of model.md §2: twice Conv1d(k, no bias) → Dropout(p) →
// BatchNorm1d(eps 1e-5, momentum 0.1) → ReLU. Sub-keys c1 bn1 c2 bn2 (the Dropout layers hold
// no tensors, so they add no keys).
class DoubleConvImpl : public torch::nn::Module {
 public:
  DoubleConvImpl(int cin, int cout, int mid, int k, double p)
      : c1(register_module("c1", conv(cin, mid, k, false))),
        drop1(register_module("drop1", torch::nn::Dropout(p))),
        bn1(register_module("bn1", torch::nn::BatchNorm1d(mid))),
        c2(register_module("c2", conv(mid, cout, k, false))),
        drop2(register_module("drop2", torch::nn::Dropout(p))),
        bn2(register_module("bn2", torch::nn::BatchNorm1d(cout))) {}

  torch::Tensor forward(const torch::Tensor& x) {
    const auto h = torch::relu(bn1(drop1(c1(x))));
    return torch::relu(bn2(drop2(c2(h))));
  }

  torch::nn::Conv1d c1;
  torch::nn::Dropout drop1;
  torch::nn::BatchNorm1d bn1;
  torch::nn::Conv1d c2;
  torch::nn::Dropout drop2;
  torch::nn::BatchNorm1d bn2;
};
TORCH_MODULE(DoubleConv);

// Down (model.md §2): MaxPool1d(2) with floor, then the DoubleConv, whose keys sit directly
// under the block's key (down1.c1.weight).
class DownImpl : public DoubleConvImpl {
 public:
  using DoubleConvImpl::DoubleConvImpl;
  torch::Tensor forward(const torch::Tensor& x) { return DoubleConvImpl::forward(torch::max_pool1d(x, 2)); }
};
TORCH_MODULE(Down);

// Linear ×2 upsampling with align_corners = true, then zero padding to the skip's length,
// ⌊d/2⌋ left and the rest right (model.md §2, Up steps 1–2).
torch::Tensor upsample_to(const torch::Tensor& x, std::int64_t length) {
  const std::int64_t up = 2 * x.size(2);
  auto y = F::interpolate(x, F::InterpolateFuncOptions()
                                 .size(std::vector<std::int64_t>{up})
                                 .mode(torch::kLinear)
                                 .align_corners(true));
  const std::int64_t d = length - up;
  if (d != 0) y = F::pad(y, F::PadFuncOptions({d / 2, d - d / 2}));
  return y;
}

// Up (model.md §2): upsample, pad, cat [skip, up], DoubleConv(cin, cout, cin/2).
class UpImpl : public DoubleConvImpl {
 public:
  UpImpl(int cin, int cout, int k, double p) : DoubleConvImpl(cin, cout, cin / 2, k, p) {}
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& skip) {
    return DoubleConvImpl::forward(torch::cat({skip, upsample_to(x, skip.size(2))}, 1));
  }
};
TORCH_MODULE(Up);

// One decoder of model.md §2 (rows 6–10): up1…up4 and the output conv `out` (with bias),
// followed by the sigmoid.
class DecoderImpl : public torch::nn::Module {
 public:
  DecoderImpl(int b, int n, int k, double p)
      : up1(register_module("up1", Up(16 * b, 4 * b, k, p))),
        up2(register_module("up2", Up(8 * b, 2 * b, k, p))),
        up3(register_module("up3", Up(4 * b, b, k, p))),
        up4(register_module("up4", Up(2 * b, b, k, p))),
        out(register_module("out", conv(b, n, k, true))) {}

  torch::Tensor forward(const torch::Tensor& x1, const torch::Tensor& x2, const torch::Tensor& x3,
                        const torch::Tensor& x4, const torch::Tensor& x5) {
    auto y = up1(x5, x4);
    y = up2(y, x3);
    y = up3(y, x2);
    y = up4(y, x1);
    return torch::sigmoid(out(y));
  }

  Up up1, up2, up3, up4;
  torch::nn::Conv1d out;
};
TORCH_MODULE(Decoder);

// The AED / ED generator (model.md §2, §4): encoder inc, down1…down4 at widths
// base·{1, 2, 4, 8, 8}, three decoders gaze, head, AU reading x1…x5.
class UNetGenerator : public Generator {
 public:
  explicit UNetGenerator(const Architecture& a)
      : inputs_(a.inputs),
        inc(register_module("inc", DoubleConv(a.inputs, a.base_width, a.base_width, a.kernel, a.dropout))),
        down1(register_module("down1", Down(a.base_width, 2 * a.base_width, 2 * a.base_width, a.kernel, a.dropout))),
        down2(register_module("down2", Down(2 * a.base_width, 4 * a.base_width, 4 * a.base_width, a.kernel, a.dropout))),
        down3(register_module("down3", Down(4 * a.base_width, 8 * a.base_width, 8 * a.base_width, a.kernel, a.dropout))),
        down4(register_module("down4", Down(8 * a.base_width, 8 * a.base_width, 8 * a.base_width, a.kernel, a.dropout))),
        dec_gaze(register_module("dec_gaze", Decoder(a.base_width, a.gaze, a.kernel, a.dropout))),
        dec_head(register_module("dec_head", Decoder(a.base_width, a.head, a.kernel, a.dropout))),
        dec_au(register_module("dec_au", Decoder(a.base_width, a.au, a.kernel, a.dropout))) {}

  torch::Tensor forward(const torch::Tensor& speech, const torch::Tensor& /*noise*/) override {
    check_btc(speech, "speech", inputs_, 16);
    const auto x1 = inc(speech);
    const auto x2 = down1(x1);
    const auto x3 = down2(x2);
    const auto x4 = down3(x3);
    const auto x5 = down4(x4);
    return torch::cat({dec_gaze(x1, x2, x3, x4, x5), dec_head(x1, x2, x3, x4, x5),
                       dec_au(x1, x2, x3, x4, x5)},
                      1);
  }

 private:
  std::int64_t inputs_;

 public:
  DoubleConv inc;
  Down down1, down2, down3, down4;
  Decoder dec_gaze, dec_head, dec_au;
};

// The AED discriminator (model.md §3): [behaviour, speech] → inc, down1…down3 → head.
class UNetDiscriminator : public Discriminator {
 public:
  explicit UNetDiscriminator(const Architecture& a)
      : behaviour_(a.outputs()),
        speech_(a.inputs),
        window_positions_(a.window_frames / 8),
        kind_(a.disc_head),
        inc(register_module("inc", DoubleConv(a.outputs() + a.inputs, a.base_width, a.base_width, a.kernel, a.dropout))),
        down1(register_module("down1", Down(a.base_width, 2 * a.base_width, 2 * a.base_width, a.kernel, a.dropout))),
        down2(register_module("down2", Down(2 * a.base_width, 4 * a.base_width, 4 * a.base_width, a.kernel, a.dropout))),
        down3(register_module("down3", Down(4 * a.base_width, 8 * a.base_width, 8 * a.base_width, a.kernel, a.dropout))) {
    const int c = 8 * a.base_width;
    if (kind_ == "patch") {
      head = register_module("head", conv(c, 1, 1, true));
    } else if (kind_ == "time_linear") {
      require(window_positions_ >= 1, "nets: disc_head time_linear needs window_frames ≥ 8, got " +
                                          std::to_string(a.window_frames));
      head = register_module("head", torch::nn::Linear(window_positions_, 1));
    } else if (kind_ == "pool") {
      head = register_module("head", torch::nn::Linear(c, 1));
    } else {
      throw std::invalid_argument("nets: unknown disc_head \"" + kind_ + "\" (known: patch, time_linear, pool)");
    }
  }

  torch::Tensor forward(const torch::Tensor& behaviour, const torch::Tensor& speech) override {
    check_btc(behaviour, "behaviour", behaviour_, 8);
    check_btc(speech, "speech", speech_, 8);
    require(behaviour.size(0) == speech.size(0) && behaviour.size(2) == speech.size(2),
            "nets: behaviour " + shape_of(behaviour) + " and speech " + shape_of(speech) + " differ in B or T");
    const auto x = down3(down2(down1(inc(torch::cat({behaviour, speech}, 1)))));
    if (kind_ == "patch") return head->as<torch::nn::Conv1d>()->forward(x);  // (B, 1, ⌊T/8⌋)
    if (kind_ == "time_linear") {
      require(x.size(2) == window_positions_, "nets: disc_head time_linear needs T = " +
                                                  std::to_string(8 * window_positions_) + " frames, got " +
                                                  std::to_string(behaviour.size(2)));
      // The original head: Linear(⌊T/8⌋ → 1) along time, one logit per channel, laid out
      // (B, 1, channels).
      return head->as<torch::nn::Linear>()->forward(x).transpose(1, 2);
    }
    return head->as<torch::nn::Linear>()->forward(x.mean(2)).unsqueeze(2);  // pool: (B, 1, 1)
  }

 private:
  std::int64_t behaviour_, speech_, window_positions_;
  std::string kind_;

 public:
  DoubleConv inc;
  Down down1, down2, down3;
  std::shared_ptr<torch::nn::Module> head;
};

// The CGAN's layers (model.md §5), registered directly in the owning module (keys fc_in,
// layer1, layer2, fc_out): fc_in (1×1 conv with bias) → LeakyReLU(0.01) → layer1 DoubleConv
// h→h→h/2 → layer2 DoubleConv h/2→h/2→h/2 → LeakyReLU(0.01) → fc_out (1×1 conv with bias).
class CganLayers {
 public:
  CganLayers(torch::nn::Module& owner, const Architecture& a, int cin, int cout)
      : fc_in(owner.register_module("fc_in", conv(cin, a.hidden_size, 1, true))),
        layer1(owner.register_module("layer1", DoubleConv(a.hidden_size, a.hidden_size / 2, a.hidden_size, a.kernel, a.dropout))),
        layer2(owner.register_module("layer2", DoubleConv(a.hidden_size / 2, a.hidden_size / 2, a.hidden_size / 2, a.kernel, a.dropout))),
        fc_out(owner.register_module("fc_out", conv(a.hidden_size / 2, cout, 1, true))) {}

  // Logits before the final activation.
  torch::Tensor forward(const torch::Tensor& x) {
    const auto leaky = F::LeakyReLUFuncOptions().negative_slope(0.01);
    const auto h = F::leaky_relu(fc_in(x), leaky);
    return fc_out(F::leaky_relu(layer2(layer1(h)), leaky));
  }

  torch::nn::Conv1d fc_in;
  DoubleConv layer1, layer2;
  torch::nn::Conv1d fc_out;
};

// CGAN generator (model.md §5): z (B, noise) repeated over T after the speech channels, sigmoid.
class CganGenerator : public Generator {
 public:
  explicit CganGenerator(const Architecture& a)
      : inputs_(a.inputs), noise_(a.noise_size), layers(*this, a, a.inputs + a.noise_size, a.outputs()) {}

  torch::Tensor forward(const torch::Tensor& speech, const torch::Tensor& noise) override {
    check_btc(speech, "speech", inputs_, 1);
    require(noise.defined() && noise.dim() == 2 && noise.size(0) == speech.size(0) && noise.size(1) == noise_,
            "nets: noise must be (B, " + std::to_string(noise_) + "), got " + shape_of(noise));
    const auto z = noise.unsqueeze(2).expand({-1, -1, speech.size(2)});
    return torch::sigmoid(layers.forward(torch::cat({speech, z}, 1)));
  }
  int noise_size() const override { return static_cast<int>(noise_); }

 private:
  std::int64_t inputs_, noise_;

 public:
  CganLayers layers;
};

// CGAN discriminator (model.md §5): [behaviour, speech] → one logit per frame, (B, 1, T).
class CganDiscriminator : public Discriminator {
 public:
  explicit CganDiscriminator(const Architecture& a)
      : behaviour_(a.outputs()), speech_(a.inputs), layers(*this, a, a.outputs() + a.inputs, 1) {}

  torch::Tensor forward(const torch::Tensor& behaviour, const torch::Tensor& speech) override {
    check_btc(behaviour, "behaviour", behaviour_, 1);
    check_btc(speech, "speech", speech_, 1);
    require(behaviour.size(0) == speech.size(0) && behaviour.size(2) == speech.size(2),
            "nets: behaviour " + shape_of(behaviour) + " and speech " + shape_of(speech) + " differ in B or T");
    return layers.forward(torch::cat({behaviour, speech}, 1));
  }

 private:
  std::int64_t behaviour_, speech_;

 public:
  CganLayers layers;
};

void check_architecture(const Architecture& a) {
  require(a.inputs > 0 && a.gaze > 0 && a.head > 0 && a.au > 0 && a.kernel > 0 && a.kernel % 2 == 1 &&
              a.dropout >= 0.0 && a.dropout < 1.0,
          "nets: invalid architecture (inputs, groups and kernel must be positive, kernel odd, dropout in [0, 1))");
  if (a.kind == ModelKind::cgan)
    require(a.hidden_size >= 2 && a.hidden_size % 2 == 0 && a.noise_size >= 0,
            "nets: CGAN hidden_size must be even and ≥ 2, noise_size ≥ 0");
  else
    require(a.base_width > 0, "nets: base_width must be positive");
}

}  // namespace

std::shared_ptr<Generator> make_generator(const Architecture& a) {
  check_architecture(a);
  if (a.kind == ModelKind::cgan) return std::make_shared<CganGenerator>(a);
  return std::make_shared<UNetGenerator>(a);
}

std::shared_ptr<Discriminator> make_discriminator(const Architecture& a) {
  check_architecture(a);
  switch (a.kind) {
    case ModelKind::aed: return std::make_shared<UNetDiscriminator>(a);
    case ModelKind::cgan: return std::make_shared<CganDiscriminator>(a);
    case ModelKind::ed: break;
  }
  throw std::invalid_argument("nets: the ED model has no discriminator (model.md §4)");
}

std::int64_t parameter_count(const torch::nn::Module& m) {
  std::int64_t n = 0;
  for (const auto& p : m.parameters()) n += p.numel();
  return n;
}

void set_dropout(torch::nn::Module& m, bool active) {
  m.apply([active](torch::nn::Module& sub) {
    if (auto* d = sub.as<torch::nn::Dropout>()) d->train(active);
  });
}

}  // namespace behave::core::nets
