#include "dialogue.hpp"

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "behave/core/conversation.hpp"
#include "behave/core/formats.hpp"
#include "behave/core/json_reader.hpp"
#include "behave/features/audio.hpp"
#include "behave/features/extractor.hpp"

namespace behave::tools {

void add_dialogue_options(CLI::App* cmd, DialogueOptions& d) {
  cmd->add_option("--partner", d.partner,
                  "The interlocutor's recording (the agent's is IN): the agent listens while it speaks and idles when both "
                  "are silent, as behaved does with a partner stream; one IN only; implies the daemon's causal smoothing");
  cmd->add_option("--partner-offset-s", d.partner_offset_s,
                  "With --partner: the partner's recording starts this many seconds before the agent's (negative: after); "
                  "rounded to 30 fps frames")
      ->check(CLI::Range(-3600.0, 3600.0))
      ->default_val(0);
  cmd->add_option("--style", d.style,
                  "Expressivity: a JSON object or name=value,... of oac spc tmp fld pwr rep (-1 to 1, 0 = neutral) and the "
                  "gains head gaze eyebrows mouth blink (0 to 2, 1 = as generated), e.g. spc=0.5,head=0.8");
  cmd->add_flag("--modes", d.modes,
                "The conversation layer without a partner: speaking while the voice is active, idle behaviour in its "
                "silences (implied by --partner)");
}

int check_dialogue_inputs(const char* tool, const std::vector<std::string>& inputs) {
  std::error_code ec;
  if (inputs.size() == 1 && !std::filesystem::is_directory(inputs[0], ec)) return 0;
  std::fprintf(stderr, "behave %s: --partner, --modes and --style take one agent recording (IN), got %zu input(s)%s\n", tool,
               inputs.size(), inputs.size() == 1 ? " (a directory)" : "");
  return 2;
}

core::Style parse_style_arg(const std::string& text) {
  nlohmann::json j = nlohmann::json::object();
  const auto first = text.find_first_not_of(" \t");
  if (first != std::string::npos && text[first] == '{') {
    try {
      j = core::parse_json(text, "--style");
    } catch (const core::JsonError& e) {
      throw std::invalid_argument(e.what());
    }
  } else {
    std::size_t at = 0;
    while (at <= text.size()) {
      const std::size_t end = std::min(text.find(',', at), text.size());
      const std::string item = text.substr(at, end - at);
      const auto eq = item.find('=');
      if (eq == std::string::npos || eq == 0)
        throw std::invalid_argument("--style: \"" + item.substr(0, 40) + "\": expected name=value (e.g. spc=0.5)");
      const std::string name = item.substr(0, eq), value = item.substr(eq + 1);
      char* rest = nullptr;
      const double v = std::strtod(value.c_str(), &rest);
      if (value.empty() || *rest != '\0')
        throw std::invalid_argument("--style." + name + " = \"" + value.substr(0, 40) + "\": must be a number");
      if (j.contains(name)) throw std::invalid_argument("--style." + name + ": given twice");
      j[name] = v;
      at = end + 1;
    }
  }
  return core::style_from_json(j, core::Style{}, "--style");
}

namespace {

std::string openface_header_with_mode() { return core::openface_columns() + ",mode\n"; }

}  // namespace

int run_dialogue_file(const char* tool, const core::BehaviourSource& source, const core::StreamOptions& so,
                      const DialogueOptions& d, const std::string& input, const std::string& output, const std::string& format,
                      std::uint64_t seed, bool quiet) {
  core::ConversationOptions co;
  co.seed = seed;
  co.modes = d.modes || !d.partner.empty();
  try {
    if (!d.style.empty()) co.style = parse_style_arg(d.style);
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "behave %s: %s\n", tool, e.what());
    return 2;
  }
  features::AudioInfo ai, pi;
  std::vector<float> agent, partner;
  try {
    agent = features::load_audio(input, &ai);
    if (!d.partner.empty()) partner = features::load_audio(d.partner, &pi);
  } catch (const features::AudioError& e) {
    std::fprintf(stderr, "behave %s: %s\n", tool, e.what());
    return 1;
  }
  if (agent.size() * static_cast<std::uint64_t>(core::kFps) / features::kSampleRateHz == 0) {
    std::fprintf(stderr, "behave %s: %s: too short: %.3f s of audio gives no 30 fps frame\n", tool, input.c_str(), ai.duration_s());
    return 1;
  }
  const auto offset = static_cast<std::int64_t>(std::lround(d.partner_offset_s * core::kFps));
  core::DialogueResult r;
  try {
    r = core::run_dialogue(source, so, agent, features::kSampleRateHz, d.partner.empty() ? nullptr : &partner,
                           features::kSampleRateHz, offset, co);
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "behave %s: %s: %s\n", tool, input.c_str(), e.what());
    return 1;
  }
  std::ofstream out(output, std::ios::binary);
  if (!out) {
    std::fprintf(stderr, "behave %s: %s: cannot write\n", tool, output.c_str());
    return 1;
  }
  std::vector<core::BehaviourFrame> frames;
  frames.reserve(r.frames.size());
  for (const auto& f : r.frames) frames.push_back(f.frame);
  const std::string style = core::style_json(co.style);
  if (format == "greta") {
    core::write_greta_csv(out, frames);
  } else if (format == "openface") {
    out << openface_header_with_mode();
    for (const auto& f : r.frames) {
      std::string row = core::openface_csv_row(f.frame);
      row.pop_back();
      out << row << ',' << core::mode_name(f.mode) << '\n';
    }
  } else {
    core::HelloInfo h;
    h.model = source.name();
    h.stream_id = "generate";
    h.source = "file";
    h.role = "agent";
    h.extra = "\"style\":" + style;
    out << core::hello_json(h) << '\n';
    for (const auto& f : r.frames) {
      core::FrameMeta m;
      m.mode = core::mode_name(f.mode);
      if (f.style_changed) m.extra = "\"style\":" + style;
      out << core::frame_json(f.frame, m) << '\n';
    }
    core::EndInfo e;
    e.stream = "generate";
    e.frames = frames.size();
    e.duration_s = ai.duration_s();
    out << core::end_json(e) << '\n';
  }
  out.close();
  if (!out) {
    std::fprintf(stderr, "behave %s: %s: write failed\n", tool, output.c_str());
    return 1;
  }
  if (!quiet) {
    std::array<std::size_t, 3> n{};
    for (const auto& f : r.frames) ++n[static_cast<std::size_t>(f.mode)];
    const double total = static_cast<double>(r.frames.size());
    std::size_t low = 0;
    for (const auto& b : r.backchannels) low += b.cue == core::Backchannel::Cue::low_pitch;
    std::printf("behave %s: %s (%.2f s)%s%s -> %s: %zu frames at 30 fps\n", tool, input.c_str(), ai.duration_s(),
                d.partner.empty() ? "" : " with partner ", d.partner.c_str(), output.c_str(), r.frames.size());
    std::printf("  modes       speaking %.0f %%, listening %.0f %%, idle %.0f %%\n", 100 * n[0] / total, 100 * n[1] / total,
                100 * n[2] / total);
    if (!d.partner.empty())
      std::printf("  partner     %.2f s, offset %lld frames; %zu back-channels (%zu low-pitch cues, %zu rising pauses)\n",
                  pi.duration_s(), static_cast<long long>(offset), r.backchannels.size(), low, r.backchannels.size() - low);
    std::printf("  style       %s\n", style.c_str());
  }
  return 0;
}

}  // namespace behave::tools
