// A private PulseAudio server for microphone tests: a null sink ("virtmic") whose monitor is the
// default source, on a Unix socket in a temporary directory, so that PortAudio (through ALSA's
// pulse plugin, Debian's libasound2-plugins) sees a real capture device fed by whatever the test
// plays into the sink. Nothing touches the machine's own audio: the server is anonymous, has no
// D-Bus, no shared memory, and clients never autospawn another one.
#pragma once

#include <sys/types.h>

#include <string>

namespace behave::test {

class PulseServer {
 public:
  // Starts pulseaudio with the sink at `sample_rate`, mono; throws std::runtime_error (with the
  // server's log) when it is not reachable within 10 s. Sets PULSE_SERVER and
  // PULSE_CLIENTCONFIG in this process, so that the programs it starts (behaved) use it.
  explicit PulseServer(int sample_rate);
  ~PulseServer();  // stops playback and the server, removes the directory
  PulseServer(const PulseServer&) = delete;
  PulseServer& operator=(const PulseServer&) = delete;

  static bool installed();  // pulseaudio, pactl and pacat are on this machine

  void start();  // again, after kill(): the same socket, sink and rate
  void kill();   // SIGKILL, as a crashing server or an unplugged device
  bool running() const { return pid_ > 0; }
  // Plays a WAV file into the sink (pacat), looped, until stop_playing() (then silence again) or
  // kill(). Between files the sink plays zeros, as a microphone in a quiet room gives: a null
  // sink with nothing playing delivers almost nothing to its monitor.
  void play(const std::string& wav);
  void stop_playing();
  // SIGSTOP / SIGCONT to the server: the capture stops without an error (a stall), then resumes.
  void freeze(bool on);
  // Seconds until a capture of the sink's monitor (parec) gets its first audio, or -1 after
  // timeout_s. A freshly started server's null sink delivers nothing to any client for its first
  // block, about 1.5 s (measured with parec and with PortAudio alike): the device is back, as a
  // capture device, when this returns.
  double wait_for_audio(double timeout_s) const;
  std::string log() const;
  const std::string& dir() const { return dir_; }

 private:
  std::string pactl(const std::string& args) const;  // runs pactl, returns its output
  void feed();  // starts the player: wav_ looped, or zeros
  std::string dir_;
  int rate_;
  pid_t pid_ = -1, player_ = -1;
  std::string wav_;
};

}  // namespace behave::test
