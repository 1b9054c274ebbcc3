#!/usr/bin/env bash
# Builds a training corpus of REAL recorded human speech (no synthesized speech, no music)
# from Debian 12 packages, as 16 kHz mono 16-bit WAV files of at least 5 s each.
#
# Usage: scripts/build_speech_corpus.sh [OUT_DIR]          (default: build/speech-corpus)
#
# Run as root, or as a user with sudo: sox, libsox-fmt-all and python3 are installed with
# apt-get when missing (idempotently). The speech packages themselves are NOT installed:
# they are fetched with `apt-get download` into OUT_DIR/.cache/debs and unpacked with
# `dpkg-deb` into OUT_DIR/.cache/root, so nothing lands system-wide. A second run reuses
# the cache (delete OUT_DIR/.cache to fetch the packages again).
#
# What it writes into OUT_DIR:
#   SOURCE_SPEAKER_NNN.wav  16 kHz mono s16 WAV, each >= 5 s. SOURCE = corpus-language
#                           (e.g. fillets-nl), SPEAKER = speaker/character label within it.
#   sources.tsv             one row per WAV: file, source, speaker, speaker_key, duration_s,
#                           package, version, licence, original_clips (paths in the package).
#                           Hold speakers out by `speaker_key` (it joins the same voice across
#                           sources, e.g. Allison Smith in asterisk-en and asterisk-es).
#   LICENCES.md             licence and attribution summary per package.
#   copyright/              the packages' own copyright files, Drascula's readmes and the Tux
#                           Paint changelog that credits its voices, verbatim.
#
# The sources (all measured on Debian 12; see LICENCES.md of a run for the numbers):
#   asterisk  asterisk-core-sounds-{en,es,fr,it,ru}-g722: professional IVR voices reading
#             prompts (sentences and words); G.722, i.e. real 16 kHz wideband audio.
#   fillets   fillets-ng-data-{cs,nl}: acted game dialogue of the two fish (Czech, Dutch);
#             fillets-ng-data is fetched only for its dialogue scripts (who says which line).
#   drascula  drascula, drascula-spanish: acted adventure-game dialogue, many characters
#             (English, Spanish); 8-bit 11 kHz originals, so the weakest audio quality here.
#   tuxpaint  tuxpaint-stamps-default: stamp descriptions read by volunteers in 9 languages
#             (mostly words and short phrases, concatenated into utterances).
#
# Processing, deterministic (byte-wise sorted lists, no randomness, sox in repeatable mode
# without dither):
#   1. list the clips of each source, drop non-speech (tones, silence, sound effects) and
#      clips shorter than 1.0 s;
#   2. cap each (source, speaker) at MAX_SPEAKER_MIN minutes, preferring the longest clips
#      (sentences over single words);
#   3. convert every chosen clip to 16 kHz mono 16-bit WAV (sox; G.722 via libspandsp);
#   4. per (source, speaker), in path order: a clip of >= 5 s becomes one file; shorter clips
#      are joined, with 0.30-0.60 s of silence between them (a fixed cycle), into utterances
#      of 8-15 s; a remainder under 5 s is appended to that speaker's previous file.
#
# Environment knobs:
#   MAX_SPEAKER_MIN  minutes of clips per (source, speaker), default 15: 2310 files, 5.9 h
#                    (silences included), 650 MB; about 7 min on a busy 2-core machine, from
#                    an empty cache (about 400 MB of downloads), about 5 CPU-minutes in all
#   SOURCES          subset of "asterisk fillets drascula tuxpaint" (default: all four)
#   JOBS             parallel conversions (default: nproc)
#   KEEP_WORK=1      keep OUT_DIR/.work (converted clips and the intermediate lists)
set -euo pipefail
export LC_ALL=C            # byte-wise sort order and '.' as decimal point, everywhere

START_TIME=$(date +%s)
OUT=${1:-build/speech-corpus}
MAX_SPEAKER_MIN=${MAX_SPEAKER_MIN:-15}
SOURCES=${SOURCES:-asterisk fillets drascula tuxpaint}
JOBS=${JOBS:-$(nproc)}

MIN_CLIP_S=1.0             # shorter clips are skipped
MIN_OUT_S=5.0              # every output is at least this long
GROUP_TARGET_S=8.0         # a group of short clips is closed once it reaches this
GROUP_MAX_S=15.0           # ... and never grows past this by adding a clip
GAPS="0.30 0.45 0.35 0.55 0.40 0.60 0.50"   # silences between joined clips, used in turn

log() { echo "speech-corpus [$(( $(date +%s) - START_TIME ))s]: $*" >&2; }
die() { log "error: $*"; exit 1; }

mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
[ "$OUT" != "/" ] || die "refusing to use / as the output directory"
CACHE=$OUT/.cache
DEBS=$CACHE/debs
ROOTS=$CACHE/root
WORK=$OUT/.work
mkdir -p "$DEBS" "$ROOTS"

# ---------------------------------------------------------------------------------------
# Tools: sox (+ all format handlers, for Ogg Vorbis) and python3 (G.722 decoding via ctypes)
# ---------------------------------------------------------------------------------------
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO=sudo; fi
APT_UPDATED=0
apt_update_once() {
  if [ "$APT_UPDATED" -eq 0 ]; then
    $SUDO apt-get update -q >&2
    APT_UPDATED=1
  fi
}
ensure_packages() {        # ensure_packages PKG... : apt-get install those not installed
  local missing=() p
  for p in "$@"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
  done
  [ ${#missing[@]} -eq 0 ] && return 0
  if [ -n "$SUDO" ] && ! command -v sudo >/dev/null; then
    die "need root (or sudo) to install: ${missing[*]}"
  fi
  log "installing ${missing[*]}"
  apt_update_once
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}" >&2
}
ensure_packages sox libsox-fmt-all python3

# ---------------------------------------------------------------------------------------
# Fetching and unpacking packages (no installation)
# ---------------------------------------------------------------------------------------
APT_DL_OPTS=()
# As root, apt would try to drop to the _apt user, who cannot write the cache directory.
if [ "$(id -u)" -eq 0 ]; then APT_DL_OPTS=(-o APT::Sandbox::User=root); fi

deb_of() {                 # deb_of PKG : path of the cached .deb (downloads it if absent)
  local pkg=$1 deb
  deb=$(find "$DEBS" -maxdepth 1 -name "${pkg}_*.deb" | sort | tail -n 1)
  if [ -z "$deb" ]; then
    log "downloading $pkg"
    if ! (cd "$DEBS" && apt-get "${APT_DL_OPTS[@]}" download -q "$pkg" >&2); then
      apt_update_once      # stale or missing package lists: refresh once and retry
      (cd "$DEBS" && apt-get "${APT_DL_OPTS[@]}" download -q "$pkg" >&2)
    fi
    deb=$(find "$DEBS" -maxdepth 1 -name "${pkg}_*.deb" | sort | tail -n 1)
  fi
  [ -n "$deb" ] || die "could not download $pkg"
  echo "$deb"
}

declare -A PKG_VERSION=()
unpack() {                 # unpack PKG TAR_PATTERN... : extract matching members (+ its docs)
  local pkg=$1; shift
  local deb root stamp want
  deb=$(deb_of "$pkg")
  root=$ROOTS/$pkg
  stamp=$root/.unpacked
  want="v2 $(basename "$deb") $*"     # bump v2 when the extraction rule changes
  if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    rm -rf "$root"
    mkdir -p "$root"
    dpkg-deb --fsys-tarfile "$deb" | tar -x -C "$root" --wildcards "$@" "./usr/share/doc/$pkg/*"
    echo "$want" > "$stamp"
  fi
  PKG_VERSION[$pkg]=$(dpkg-deb -f "$deb" Version)
}

# Licence of each package, as stated in its /usr/share/doc/PKG/copyright.
declare -A LICENCE=(
  [asterisk-core-sounds-en-g722]="CC-BY-SA-3.0"
  [asterisk-core-sounds-es-g722]="CC-BY-SA-3.0"
  [asterisk-core-sounds-fr-g722]="CC-BY-SA-3.0"
  [asterisk-core-sounds-it-g722]="CC-BY-3.0"
  [asterisk-core-sounds-ru-g722]="CC-BY-3.0"
  [fillets-ng-data-cs]="GPL-2"
  [fillets-ng-data-nl]="GPL-2"
  [drascula]="Drascula-License (free redistribution and modification; mark modified versions)"
  [drascula-spanish]="Drascula-License (free redistribution and modification; mark modified versions)"
  [tuxpaint-stamps-default]="GPL-2"
)
declare -A CREDIT=(
  [asterisk-core-sounds-en-g722]="Recorded by Allison Smith (theivrvoice.com); financial contributions Digium, Inc. Copyright 2003-2010 Allison Smith."
  [asterisk-core-sounds-es-g722]="Recorded by Allison Smith (theivrvoice.com); financial contributions Digium, Inc. Copyright 2003-2010 Allison Smith."
  [asterisk-core-sounds-fr-g722]="Recorded by June Wallack (junewallack.com); translated by Clod Patry, Kristopher Lalletti, June Wallack. Copyright 2006-2008 June Wallack."
  [asterisk-core-sounds-it-g722]="Recorded by Carlo Flora (carloflora.com); translated by Silvia Petrin. Copyright 2012 Carlo Flora."
  [asterisk-core-sounds-ru-g722]="Provided by Maxim Topal (ivrvoice.ru). Copyright 2010 Maxim."
  [fillets-ng-data-cs]="Fish Fillets NG: Ivo and Pavel Danihelka, ALTAR interactive and contributors (Czech voices)."
  [fillets-ng-data-nl]="Fish Fillets NG: Ivo and Pavel Danihelka, ALTAR interactive and contributors (Dutch voices)."
  [drascula]="Drascula: The Vampire Strikes Back, Copyright 1996-2008 Alcachofa Soft S.L. (English voices)."
  [drascula-spanish]="Drascula: The Vampire Strikes Back, Copyright 1996-2008 Alcachofa Soft S.L. (Spanish voices)."
  [tuxpaint-stamps-default]="Tux Paint stamps, Copyright 2002-2022 Bill Kendrick and contributors; descriptive sounds recorded by volunteer translators (see the package changelog)."
)

rm -rf "$WORK"
mkdir -p "$WORK/clips"
CLIPS=$WORK/clips.tsv      # source speaker speaker_key package decoder duration_s path_in_package
: > "$CLIPS"

ogg_durations() {          # stdin: file paths; stdout: "duration<TAB>path" (0 if unreadable)
  local list=$WORK/ogg.list durs=$WORK/ogg.durs
  cat > "$list"
  if ! xargs -d '\n' -r soxi -D < "$list" > "$durs" 2>/dev/null \
     || [ "$(wc -l < "$durs")" -ne "$(wc -l < "$list")" ]; then
    : > "$durs"            # a file soxi cannot read shifts the batch output: go one by one
    while IFS= read -r f; do soxi -D "$f" 2>/dev/null || echo 0; done < "$list" > "$durs"
  fi
  paste "$durs" "$list"
}

has_source() { case " $SOURCES " in *" $1 "*) return 0 ;; esac; return 1; }

# --- asterisk: one voice directory per package, e.g. sounds/en_US_f_Allison ---------------
if has_source asterisk; then
  for lang in en es fr it ru; do
    pkg=asterisk-core-sounds-$lang-g722
    unpack "$pkg" './usr/share/asterisk/sounds/*'
    root=$ROOTS/$pkg
    for dir in "$root"/usr/share/asterisk/sounds/*/; do
      voice=$(basename "$dir")                           # en_US_f_Allison -> allison
      spk=$(echo "${voice##*_}" | tr 'A-Z' 'a-z')
      # G.722 at 64 kbit/s: 8000 bytes per second. Non-speech prompts are excluded:
      # silence/*, beeps, two-tone signals, the conference join/leave tones, the monkeys.
      find "$dir" -type f -name '*.g722' -printf '%s\t%P\n' | sort -t $'\t' -k2,2 |
        awk -F '\t' -v OFS='\t' -v src="asterisk-$lang" -v spk="$spk" -v pkg="$pkg" \
            -v base="${dir#"$root"}" '
          $2 ~ /^silence\// { next }
          $2 ~ /^(beep|beeperr|ascending-2tone|descending-2tone|confbridge-join|confbridge-leave|tt-monkeys)\.g722$/ { next }
          { print src, spk, spk, pkg, "g722", sprintf("%.3f", $1 / 8000), base $2 }' >> "$CLIPS"
    done
  done
fi

# --- fillets: the speaking character of each line comes from the dialogue scripts --------
if has_source fillets; then
  unpack fillets-ng-data './usr/share/games/fillets-ng/script/*/dialogs_en.lua'
  # dialogId("vit-m-hlava", "font_small", "...") -> vit-m-hlava<TAB>font_small
  cat "$ROOTS"/fillets-ng-data/usr/share/games/fillets-ng/script/*/dialogs_en.lua |
    sed -n 's/^[[:space:]]*dialogId("\([^"]*\)",[[:space:]]*"\([^"]*\)".*/\1\t\2/p' |
    sort -u > "$WORK/fillets-speakers.tsv"
  for lang in cs nl; do
    pkg=fillets-ng-data-$lang
    unpack "$pkg" "./usr/share/games/fillets-ng/sound/*/$lang/*.ogg"
    root=$ROOTS/$pkg
    find "$root/usr/share/games/fillets-ng/sound" -path "*/$lang/*" -type f -name '*.ogg' | sort |
      ogg_durations |
      awk -F '\t' -v OFS='\t' -v src="fillets-$lang" -v pkg="$pkg" -v root="$root" \
          -v map="$WORK/fillets-speakers.tsv" '
        BEGIN { while ((getline l < map) > 0) { split(l, a, "\t"); font[a[1]] = a[2] } }
        {
          id = $2; sub(/.*\//, "", id); sub(/\.ogg$/, "", id)
          # only the two fish: the other characters are few, mixed and partly processed voices
          if (font[id] == "font_small") spk = "smallfish"
          else if (font[id] == "font_big") spk = "bigfish"
          else next
          path = substr($2, length(root) + 1)
          print src, spk, src "-" spk, pkg, "sox", $1, path
        }' >> "$CLIPS"
  done
fi

# --- drascula: raw unsigned 8-bit mono 11025 Hz; the file-name prefix names the character
if has_source drascula; then
  for pair in drascula:en drascula-spanish:es; do
    pkg=${pair%%:*}; lang=${pair##*:}
    unpack "$pkg" "./usr/share/scummvm/drascula/$lang/*.ALS"
    root=$ROOTS/$pkg
    # 123.ALS = the hero (John Hacker); D12.ALS, VB3.ALS, BJ5.ALS ... = other characters;
    # S*.ALS are sound effects and are skipped.
    find "$root/usr/share/scummvm/drascula/$lang" -type f -name '*.ALS' -printf '%s\t%P\n' |
      sort -t $'\t' -k2,2 |
      awk -F '\t' -v OFS='\t' -v src="drascula-$lang" -v pkg="$pkg" \
          -v base="/usr/share/scummvm/drascula/$lang/" '
        {
          pre = $2; sub(/[0-9]+\.ALS$/, "", pre)
          if (pre == "S") next
          spk = (pre == "") ? "john" : tolower(pre)
          print src, spk, src "-" spk, pkg, "u8-11025", sprintf("%.3f", $1 / 11025), base $2
        }' >> "$CLIPS"
  done
fi

# --- tuxpaint: STAMP_desc_LL.ogg, read by volunteers (one or a few voices per language) --
if has_source tuxpaint; then
  TUX_LANGS="be bg ca da el es fr ro ru"
  pkg=tuxpaint-stamps-default
  patterns=()
  for lang in $TUX_LANGS; do patterns+=("./usr/share/tuxpaint/stamps/*_desc_$lang.ogg"); done
  unpack "$pkg" "${patterns[@]}"
  root=$ROOTS/$pkg
  find "$root/usr/share/tuxpaint/stamps" -type f -name '*_desc_*.ogg' | sort | ogg_durations |
    awk -F '\t' -v OFS='\t' -v pkg="$pkg" -v root="$root" -v langs=" $TUX_LANGS " '
      {
        lang = $2; sub(/.*_desc_/, "", lang); sub(/\.ogg$/, "", lang)
        if (index(langs, " " lang " ") == 0) next
        print "tuxpaint-" lang, "volunteers", "tuxpaint-" lang, pkg, "sox", $1, substr($2, length(root) + 1)
      }' >> "$CLIPS"
fi

[ -s "$CLIPS" ] || die "no clips found (SOURCES='$SOURCES')"

# ---------------------------------------------------------------------------------------
# Selection: skip clips < MIN_CLIP_S; per (source, speaker) keep the longest clips until
# MAX_SPEAKER_MIN minutes are reached; then restore path order for grouping.
# ---------------------------------------------------------------------------------------
SELECTED=$WORK/selected.tsv
awk -F '\t' -v min="$MIN_CLIP_S" '$6 + 0 >= min + 0' "$CLIPS" |
  sort -t $'\t' -k1,1 -k2,2 -k6,6gr -k7,7 |
  awk -F '\t' -v OFS='\t' -v cap="$(awk -v m="$MAX_SPEAKER_MIN" 'BEGIN { print m * 60 }')" '
    { k = $1 SUBSEP $2; if (sum[k] < cap) { sum[k] += $6; print } }' |
  sort -t $'\t' -k1,1 -k2,2 -k7,7 |
  awk -F '\t' -v OFS='\t' '{ print sprintf("%06d", NR), $0 }' > "$SELECTED"
# columns now: id source speaker speaker_key package decoder duration path
log "selected $(wc -l < "$SELECTED") of $(wc -l < "$CLIPS") clips"


# ---------------------------------------------------------------------------------------
# Conversion to 16 kHz mono s16 WAV, in parallel (each output depends on one input only).
# sox: -R repeatable mode and -D no dither keep the output bit-identical across runs; -G
# lowers a clip's gain only where resampling would otherwise make it clip; -V1 shows errors;
# `rate -h` (sox's default high quality) costs half the time of -v, for no audible difference
# at 16 kHz.
# A clip that cannot be decoded is dropped (reported below), it does not stop the build.
# ---------------------------------------------------------------------------------------
job_list() {               # job_list DECODER : "input<TAB>clips/ID.wav" for that decoder
  awk -F '\t' -v OFS='\t' -v roots="$ROOTS" -v dec="$1" \
    '$6 == dec { print roots "/" $5 $8, "clips/" $1 ".wav" }' "$SELECTED"
}
cd "$WORK"
job_list sox > jobs-sox.tsv
job_list u8-11025 > jobs-u8.tsv
job_list g722 > jobs-g722.tsv

if [ -s jobs-sox.tsv ]; then
  log "converting $(wc -l < jobs-sox.tsv) Ogg Vorbis clips"
  tr '\t\n' '\0\0' < jobs-sox.tsv | xargs -0 -n 2 -P "$JOBS" sh -c \
    'sox -V1 -R -D -G "$1" -b 16 -e signed-integer -c 1 "$2" rate -h 16000 || rm -f "$2"' sox-ogg
fi
if [ -s jobs-u8.tsv ]; then
  log "converting $(wc -l < jobs-u8.tsv) raw 8-bit clips"
  tr '\t\n' '\0\0' < jobs-u8.tsv | xargs -0 -n 2 -P "$JOBS" sh -c \
    'sox -V1 -R -D -G -t raw -r 11025 -e unsigned-integer -b 8 -c 1 "$1" -b 16 -e signed-integer -c 1 "$2" rate -h 16000 || rm -f "$2"' sox-u8
fi
if [ -s jobs-g722.tsv ]; then
  # G.722 (ITU-T, 64 kbit/s, 16 kHz) is not read by sox: decode it with libspandsp, taken
  # from its Debian package (unpacked into the cache like the data, not installed).
  spandsp_pkg=""
  for p in libspandsp2 libspandsp2t64; do
    if apt-cache show "$p" > /dev/null 2>&1; then spandsp_pkg=$p; break; fi
  done
  [ -n "$spandsp_pkg" ] || { apt_update_once; spandsp_pkg=libspandsp2; }
  unpack "$spandsp_pkg" './usr/lib/*/libspandsp.so.2*'
  spandsp_so=$(find "$ROOTS/$spandsp_pkg" -name 'libspandsp.so.2*' -type f | sort | head -n 1)
  [ -n "$spandsp_so" ] || die "libspandsp.so.2 not found in $spandsp_pkg"
  ensure_packages libtiff6                               # libspandsp's only dependency besides libc
  log "decoding $(wc -l < jobs-g722.tsv) G.722 clips"
  python3 - "$spandsp_so" jobs-g722.tsv <<'PY'
import array, ctypes, sys, wave
lib = ctypes.CDLL(sys.argv[1])
lib.g722_decode_init.restype = ctypes.c_void_p
lib.g722_decode_init.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int]
lib.g722_decode.restype = ctypes.c_int
lib.g722_decode.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int]
lib.g722_decode_free.argtypes = [ctypes.c_void_p]
for line in open(sys.argv[2], encoding="utf-8"):
    src, dst = line.rstrip("\n").split("\t")
    data = open(src, "rb").read()
    state = lib.g722_decode_init(None, 64000, 0)        # 64 kbit/s, 16 kHz output, unpacked
    pcm = (ctypes.c_int16 * (2 * len(data) + 2))()
    n = lib.g722_decode(state, pcm, data, len(data))
    lib.g722_decode_free(state)
    samples = array.array("h", pcm[:n])
    if sys.byteorder == "big":
        samples.byteswap()                              # WAV is little-endian
    with wave.open(dst, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(16000)
        w.writeframes(samples.tobytes())
PY
fi

# Durations of the converted clips (exact, from the WAV headers); drop clips that failed.
awk -F '\t' '{ print "clips/" $1 ".wav" }' "$SELECTED" > clip-files.list
: > clip-durs.tsv
while IFS= read -r f; do [ -f "$f" ] && echo "$f"; done < clip-files.list > clip-ok.list
xargs -d '\n' -r soxi -D < clip-ok.list | paste - clip-ok.list > clip-durs.tsv
failed=$(( $(wc -l < clip-files.list) - $(wc -l < clip-durs.tsv) ))
[ "$failed" -eq 0 ] || log "warning: $failed clip(s) could not be converted and were dropped"

# ---------------------------------------------------------------------------------------
# Grouping into output utterances (see the header for the rules)
# ---------------------------------------------------------------------------------------
# plan.tsv: name source speaker speaker_key package n_clips original_paths inputs
awk -F '\t' -v OFS='\t' -v minout="$MIN_OUT_S" -v target="$GROUP_TARGET_S" \
    -v gmax="$GROUP_MAX_S" -v gaps="$GAPS" -v durs=clip-durs.tsv '
  BEGIN {
    while ((getline l < durs) > 0) { split(l, a, "\t"); d = a[2]; sub(/^clips\//, "", d); sub(/\.wav$/, "", d); dur[d] = a[1] }
    ng = split(gaps, G, " "); gi = 0; maxgap = 0
    for (i = 1; i <= ng; i++) if (G[i] + 0 > maxgap) maxgap = G[i] + 0
  }
  function nextgap() { gi = gi % ng + 1; return G[gi] }
  function siltok(g) { return sprintf("sil/%03d.wav", g * 100 + 0.5) }
  function newout(    o) {
    o = ++no; cnt[key]++
    oname[o] = src "_" spk "_" sprintf("%03d", cnt[key])
    osrc[o] = src; ospk[o] = spk; okey[o] = skey; opkg[o] = pkg
    return o
  }
  function emit_pending(    o) {
    o = newout(); oseq[o] = pseq; opaths[o] = ppaths; on[o] = pn; odur[o] = psum
    last = o; pseq = ""; ppaths = ""; pn = 0; psum = 0
  }
  function finish(    g) {            # end of a speaker: place the pending short clips
    if (pn == 0) return
    if (psum >= minout) { emit_pending(); return }
    if (last > 0) {                   # too short alone: append to the previous output
      g = nextgap()
      oseq[last] = oseq[last] " " siltok(g) " " pseq; opaths[last] = opaths[last] ";" ppaths
      on[last] += pn; odur[last] += g + psum
    } else dropped += pn
    pseq = ""; ppaths = ""; pn = 0; psum = 0
  }
  {
    id = $1
    if (!(id in dur)) next            # conversion failed
    if ($2 SUBSEP $3 != key) { finish(); key = $2 SUBSEP $3; src = $2; spk = $3; skey = $4; pkg = $5; last = 0 }
    d = dur[id] + 0; tok = "clips/" id ".wav"
    if (d >= minout) {                # long enough on its own
      o = newout(); oseq[o] = tok; opaths[o] = $8; on[o] = 1; odur[o] = d; last = o
      next
    }
    if (pn > 0 && psum + maxgap + d > gmax) emit_pending()
    if (pn > 0) { g = nextgap(); pseq = pseq " " siltok(g); psum += g; ppaths = ppaths ";" }
    pseq = pseq (pn > 0 ? " " : "") tok; ppaths = ppaths $8; psum += d; pn++
    if (psum >= target) emit_pending()
  }
  END {
    finish()
    for (o = 1; o <= no; o++) print oname[o], osrc[o], ospk[o], okey[o], opkg[o], on[o], opaths[o], oseq[o]
    if (dropped) printf "speech-corpus: %d short clip(s) of speakers with < 5 s in total were dropped\n", dropped > "/dev/stderr"
  }' "$SELECTED" > plan.tsv

# Remove the outputs of an earlier run, then write the new ones. All clips are 16 kHz mono
# s16 WAV by now, so joining them is plain sample copying (one python3 process, no sox per
# file); "sil/030.wav" in a plan stands for 0.30 s of digital silence. It prints each output's
# exact duration, in plan order.
find "$OUT" -maxdepth 1 -type f \( -name '*.wav' -o -name sources.tsv -o -name LICENCES.md \) -delete
rm -rf "$OUT/copyright"
log "writing $(wc -l < plan.tsv) WAV files"
python3 - plan.tsv "$OUT" > out-durs.txt <<'PY'
import os, sys, wave
RATE = 16000
for line in open(sys.argv[1], encoding="utf-8"):
    fields = line.rstrip("\n").split("\t")
    name, seq = fields[0], fields[7].split()
    chunks, frames = [], 0
    for tok in seq:
        if tok.startswith("sil/"):
            n = round(int(tok[4:-4]) / 100 * RATE)
            chunks.append(b"\0\0" * n)
        else:
            with wave.open(tok, "rb") as w:
                if (w.getnchannels(), w.getsampwidth(), w.getframerate()) != (1, 2, RATE):
                    sys.exit("unexpected format: " + tok)
                n = w.getnframes()
                chunks.append(w.readframes(n))
        frames += n
    path = os.path.join(sys.argv[2], name + ".wav")
    with wave.open(path + ".tmp", "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(RATE)
        w.writeframes(b"".join(chunks))
    os.replace(path + ".tmp", path)
    print("%.3f" % (frames / RATE))
PY
[ "$(wc -l < out-durs.txt)" -eq "$(wc -l < plan.tsv)" ] || die "writing the WAV files failed"

# ---------------------------------------------------------------------------------------
# sources.tsv, LICENCES.md and the packages' copyright files
# ---------------------------------------------------------------------------------------
: > pkg-info.tsv
for pkg in "${!PKG_VERSION[@]}"; do
  [ -n "${LICENCE[$pkg]:-}" ] || continue                 # helper packages (scripts, decoder)
  printf '%s\t%s\t%s\t%s\n' "$pkg" "${PKG_VERSION[$pkg]}" "${LICENCE[$pkg]}" "${CREDIT[$pkg]}" >> pkg-info.tsv
done
sort -o pkg-info.tsv pkg-info.tsv

{
  printf 'file\tsource\tspeaker\tspeaker_key\tduration_s\tpackage\tversion\tlicence\toriginal_clips\n'
  paste out-durs.txt plan.tsv | awk -F '\t' -v OFS='\t' -v info=pkg-info.tsv '
    BEGIN { while ((getline l < info) > 0) { split(l, a, "\t"); ver[a[1]] = a[2]; lic[a[1]] = a[3] } }
    { print $2 ".wav", $3, $4, $5, $1, $6, ver[$6], lic[$6], $8 }'
} > "$OUT/sources.tsv"

mkdir -p "$OUT/copyright"
for pkg in "${!PKG_VERSION[@]}"; do
  [ -n "${LICENCE[$pkg]:-}" ] || continue
  cp "$ROOTS/$pkg/usr/share/doc/$pkg/copyright" "$OUT/copyright/$pkg.copyright"
  # the Drascula licence asks for its readme to travel with the data
  # tuxpaint's upstream changelog is where the volunteer voices are credited
  if [ "$pkg" = tuxpaint-stamps-default ]; then
    cp "$ROOTS/$pkg/usr/share/doc/$pkg/changelog.gz" "$OUT/copyright/$pkg.changelog.gz"
  fi
  for readme in readme.txt readme_international.txt; do
    if [ -f "$ROOTS/$pkg/usr/share/doc/$pkg/$readme" ]; then
      cp "$ROOTS/$pkg/usr/share/doc/$pkg/$readme" "$OUT/copyright/$pkg.$readme"
    fi
  done
done

{
  cat <<'MD'
# Speech corpus: sources and licences

Every WAV file here is a modified version of recordings taken from the Debian 12 packages
below: decoded, mixed to mono, resampled to 16 kHz 16-bit, and (for clips under 5 s) joined
with 0.30-0.60 s of digital silence into longer utterances. `sources.tsv` names, for each
file, the package, version, licence and the original clips (paths inside the package). The
packages' complete copyright files, the Drascula readmes and the Tux Paint changelog (which
credits the volunteers who recorded its descriptions) are in `copyright/`.

Obligations when redistributing these files or derived works: keep the attributions below;
CC-BY-SA-3.0 material (asterisk en/es/fr) must be shared under the same licence; CC-BY-3.0
material (asterisk it/ru) needs attribution and a note of the changes; GPL-2 material
(fillets, tuxpaint) comes with the GPL-2 terms (these recordings are their own preferred form);
the Drascula licence allows free redistribution and modification provided its readme and
copyright notices are kept and modified versions are marked as such (as stated here).

| package | version | licence | files | minutes | credits |
| --- | --- | --- | ---: | ---: | --- |
MD
  awk -F '\t' -v info=pkg-info.tsv '
    BEGIN { while ((getline l < info) > 0) { split(l, a, "\t"); n++; P[n] = a[1]; ver[a[1]] = a[2]; lic[a[1]] = a[3]; cred[a[1]] = a[4] } }
    NR > 1 { files[$6]++; sec[$6] += $5 }
    END { for (i = 1; i <= n; i++) { p = P[i]; if (files[p]) printf "| %s | %s | %s | %d | %.1f | %s |\n", p, ver[p], lic[p], files[p], sec[p] / 60, cred[p] } }' \
    "$OUT/sources.tsv"
  cat <<'MD'

## Speakers

`speaker_key` in `sources.tsv` identifies a voice across sources, for holding speakers out:
the same key means the same person. Known limits: `allison` (asterisk-en and asterisk-es) is
one speaker in two languages; the fillets keys are the two fish of each dubbing (one actor
each); drascula keys are characters (file-name prefixes: `john` is the hero, others such as
`d`, `vb`, `bj`, `i`, `l`, `t`, `e`, `p`, `b`, `f` are the other characters), and one actor may
voice several characters, so hold drascula out by `source`; the tuxpaint keys are languages,
each read by one or a few volunteers, so hold them out whole as well.

| source | speaker | speaker_key | files | minutes |
| --- | --- | --- | ---: | ---: |
MD
  awk -F '\t' 'NR > 1 { k = $2 "\t" $3 "\t" $4; if (!(k in f)) ord[++n] = k; f[k]++; s[k] += $5 }
    END { for (i = 1; i <= n; i++) { split(ord[i], a, "\t"); printf "| %s | %s | %s | %d | %.1f |\n", a[1], a[2], a[3], f[ord[i]], s[ord[i]] / 60 } }' \
    "$OUT/sources.tsv"
} > "$OUT/LICENCES.md"

cd "$OUT"
[ "${KEEP_WORK:-0}" = 1 ] || rm -rf "$WORK"

# Summary
awk -F '\t' 'NR > 1 { if (!($2 in f)) ord[++n] = $2; f[$2]++; s[$2] += $5; F++; S += $5 }
  END {
    for (i = 1; i <= n; i++) printf "speech-corpus:   %-14s %5d files %7.1f min\n", ord[i], f[ord[i]], s[ord[i]] / 60 > "/dev/stderr"
    printf "speech-corpus: total %d files, %.1f min\n", F, S / 60 > "/dev/stderr"
  }' sources.tsv
log "done in $(( $(date +%s) - START_TIME )) s: $OUT"
