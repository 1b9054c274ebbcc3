#!/usr/bin/env python3
"""Writes the seed corpora of tests/fuzz/corpus/ (run from the repository root after a release
build; the seeds are committed, this script says how they were made). Each seed is a small valid
input, or a near miss, of one parser: the fuzzer mutates from there."""
import io, json, math, os, struct, subprocess, sys, wave

root = os.path.dirname(os.path.abspath(__file__))
out = os.path.join(root, "corpus")
repo = os.path.dirname(os.path.dirname(root))


def put(target, name, data):
    d = os.path.join(out, target)
    os.makedirs(d, exist_ok=True)
    if isinstance(data, str):
        data = data.encode()
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


# WebSocket control messages (protocols.md §2.3)
for i, m in enumerate([
        {"type": "start", "format": "s16le", "sample_rate": 16000},
        {"type": "start", "format": "f32le", "sample_rate": 48000, "channels": 2, "stream_id": "tts", "frames": False},
        {"type": "start", "format": "s16le", "sample_rate": 1e400},
        {"type": "start", "format": "s16le", "sample_rate": 16000, "stream_id": "udp-60"},
        {"type": "stop"},
        {"type": "bogus"}]):
    put("ws_control", f"msg{i}.json", json.dumps(m).replace("1e+400", "1e400").replace("Infinity", "1e400"))
put("ws_control", "not_json.txt", "{\"type\":\"start\",")

# PCM: byte 0 format (even s16le, odd f32le), byte 1 channels - 1, then samples
put("pcm", "s16_mono", bytes([0, 0]) + struct.pack("<8h", 0, 1000, -1000, 32767, -32768, 5, 6, 7))
put("pcm", "s16_stereo", bytes([0, 1]) + struct.pack("<4h", 1, 2, 3, 4))
put("pcm", "f32_mono", bytes([1, 0]) + struct.pack("<4f", 0.0, 0.5, -1.5, 1.0))
put("pcm", "f32_nan", bytes([1, 0]) + struct.pack("<2f", float("nan"), 0.0))
put("pcm", "odd_length", bytes([0, 0, 1, 2, 3]))


# UDP: records [u16 dt_ms][u16 length][datagram]
def udp(flags, sid, seq, rate, n, first, fmt=1, ch=1):
    payload = struct.pack(f"<{n * ch}h", *([100] * (n * ch))) if fmt == 1 else struct.pack(f"<{n * ch}f", *([0.1] * (n * ch)))
    return b"BHVA" + struct.pack("<BBBBIIIHHQ", 1, fmt, ch, flags, sid, seq, rate, n, 0, first) + payload


def rec(dt, d):
    return struct.pack("<HH", dt, len(d)) + d


put("udp", "stream", b"".join(rec(20, udp(1 if i == 0 else (2 if i == 4 else 0), 7, i, 16000, 160, 160 * i)) for i in range(5)))
put("udp", "gap_restart", rec(0, udp(1, 3, 0, 16000, 80, 0)) + rec(20, udp(0, 3, 1, 16000, 80, 80)) +
    rec(20, udp(0, 3, 2, 16000, 80, 80 + 16000 * 3)) + rec(5, udp(1, 3, 3, 16000, 80, 0)))
put("udp", "reorder_dup", rec(0, udp(0, 9, 1, 8000, 40, 40, fmt=2, ch=2)) + rec(1, udp(0, 9, 0, 8000, 40, 0, fmt=2, ch=2)) +
    rec(1, udp(0, 9, 0, 8000, 40, 0, fmt=2, ch=2)) + rec(3000, udp(2, 9, 2, 8000, 0, 80, fmt=2, ch=2)))
put("udp", "many_streams", b"".join(rec(1, udp(1, s, 0, 48000, 48, 0)) for s in range(1, 6)))
put("udp", "bad", rec(0, b"BHVA" + bytes(10)) + rec(0, b"XXXX" + bytes(28)))

# HTTP request targets
for i, t in enumerate(["/", "/index.html", "/v1/frames?stream=tts&token=a%20b", "/a/b/", "/%2e%2e/etc/passwd",
                       "/a/../b", "/.hidden", "/a\\b", "/%00", "http://host/x", "/v1/audio?stream=mic&x", "/viewer.js?v=1#f",
                       "/%E2%82%AC.svg", "//double"]):
    put("http_target", f"t{i}", t)
put("http_target", "origin", "http://localhost:8765")

# Authorization headers
for i, h in enumerate(["Bearer s3cr3t", "bearer s3cr3t", "Bearer  s3cr3t", "Basic dXNlcjpw", "Bearer", "Bearer ",
                       "BEARER s3cr3u", "Bearer s3cr3t extra"]):
    put("authorization", f"h{i}", h)

# Daemon configuration
with open(os.path.join(repo, "systemd", "behaved.example.json")) as f:
    put("config", "default.json", f.read())
put("config", "small.json", json.dumps({"model": "rules", "source": {"mode": "file"}, "http": {"bind": "127.0.0.1:0"}}))
put("config", "typo.json", '{"ws": {"max_client": 3}}')
put("config", "range.json", '{"ws": {"max_clients": 0}}')
put("config", "dup.json", '{"model": "a", "model": "b"}')
put("config", "udp.json", json.dumps({"udp_in": {"enabled": True, "bind": "127.0.0.1:0", "jitter_ms": 20},
                                      "udp_out": {"targets": ["127.0.0.1:9000"]}}))

# Bundle manifest and self-test
with open(os.path.join(repo, "models", "default", "manifest.json")) as f:
    manifest = f.read()
put("manifest", "default.json", manifest)
m = json.loads(manifest)
m["format_version"] = "1.7"
put("manifest", "newer_minor.json", json.dumps(m))
m["inputs"][3]["max"] = None
put("manifest", "nan_range.json", json.dumps(m))
put("manifest", "empty_object.json", "{}")
for w in (1, 3):
    put("selftest", f"w{w}.json", bytes([w - 1]) + json.dumps({"frames": w, "output": [0.01 * i for i in range(28 * w)]}).encode())
put("selftest", "wrong_frames.json", bytes([0]) + json.dumps({"frames": 2, "output": [0.0] * 28}).encode())
put("selftest", "not_number.json", bytes([0]) + json.dumps({"frames": 1, "output": ["x"] * 28}).encode())

# corpus.json
put("corpus_json", "full.json", json.dumps({"name": "demo", "description": "d", "licence": "CC-BY-4.0",
                                            "openface_version": "2.2.0",
                                            "files": {"a": {"speaker": "s1", "split": "train"}, "b": {"split": "val"}}}))
put("corpus_json", "bad_split.json", json.dumps({"files": {"a": {"split": "test"}}}))
put("corpus_json", "empty.json", "{}")

# OpenFace CSV: the first rows of the rules teacher's output for a tone
sample = os.path.join(repo, "tests", "data", "synth_tone150.wav")
tool = os.path.join(repo, "build", "bin", "behave")
csv = subprocess.run([tool, "rules", sample, "-o", "/dev/stdout", "-q"], check=True, capture_output=True).stdout.decode()
lines = csv.splitlines()
put("openface_csv", "rules.csv", "\n".join(lines[:12]) + "\n")
hdr = lines[0].split(",")
put("openface_csv", "spaced_header.csv", ", ".join(hdr) + "\n" + "\n".join(l.replace(",", ", ") for l in lines[1:4]) + "\n")
put("openface_csv", "missing_row.csv", "\n".join([lines[0], lines[1], lines[3]]) + "\n")
put("openface_csv", "nan_cell.csv", lines[0] + "\n" + lines[1].replace("1.00,1,", "nan,1,", 1) + "\n")


# Audio files
def wav(rate, ch, width, frames, fmt_tag=None):
    b = io.BytesIO()
    w = wave.open(b, "wb")
    w.setnchannels(ch)
    w.setsampwidth(width)
    w.setframerate(rate)
    if width == 1:
        data = bytes((128 + int(100 * math.sin(i / 5))) & 255 for i in range(frames * ch))
    elif width == 2:
        data = struct.pack(f"<{frames * ch}h", *(int(8000 * math.sin(i / 5)) for i in range(frames * ch)))
    else:
        data = b"".join(int(8000 * 65536 * math.sin(i / 5)).to_bytes(4, "little", signed=True) for i in range(frames * ch))
    w.writeframes(data)
    w.close()
    return b.getvalue()


put("audio_file", "s16_16k.wav", wav(16000, 1, 2, 400))
put("audio_file", "s16_44k_stereo.wav", wav(44100, 2, 2, 300))
put("audio_file", "u8_8k.wav", wav(8000, 1, 1, 200))
put("audio_file", "s32_48k.wav", wav(48000, 1, 4, 200))
full = wav(16000, 1, 2, 400)
put("audio_file", "truncated.wav", full[:300])
f32 = bytearray(wav(22050, 1, 2, 100))
# a float WAV: format tag 3, 32-bit
data = struct.pack("<100f", *(0.3 * math.sin(i / 4) for i in range(100)))
hdr = b"RIFF" + struct.pack("<I", 36 + len(data)) + b"WAVEfmt " + struct.pack("<IHHIIHH", 16, 3, 1, 22050, 22050 * 4, 4, 32) + b"data" + struct.pack("<I", len(data))
put("audio_file", "f32_22k.wav", hdr + data)
print("seeds written to", out)
