#!/bin/sh
# Regenerate dialogue_agent.wav and dialogue_partner.wav (16 kHz mono s16, the same length): two
# espeak-ng voices taking turns, as an agent's and an interlocutor's microphone would record them.
# Each file holds its speaker's turns and silence while the other speaks. Turns (start s): agent
# 0.5, partner after a 0.25 s gap, agent after 0.3 s, partner after 0.2 s, agent after 0.4 s.
# Requires espeak-ng and sox; the shipped files were made with espeak-ng 1.51 and SoX 14.4.2
# (Debian 12), so a regenerated pair may differ slightly.
# Usage: make_dialogue.sh [OUTDIR]
set -eu
OUT=${1:-$(dirname "$0")}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
say() {  # say NAME VOICE PITCH SPEED TEXT
  espeak-ng -v "$2" -p "$3" -s "$4" -w "$T/raw_$1.wav" "$5"
  sox -D "$T/raw_$1.wav" -r 16000 -c 1 -b 16 -e signed-integer "$T/$1.wav" rate -v
}
len() { soxi -D "$1"; }
say a1 en-us 45 165 "Good morning. I looked at the plans you sent me yesterday, and I think the second floor needs more light."
say p1 en-gb+f3 70 170 "Really? We moved the windows twice already. What would you change?"
say a2 en-us 45 165 "Two skylights above the stairs, and a wider door to the terrace. It would not cost much."
say p2 en-gb+f3 70 170 "That sounds reasonable. I will ask the architect about the roof, and call you back on Friday."
say a3 en-us 45 165 "Perfect. Thank you."
# Timeline: each turn starts a gap after the previous one ends; dialogue_turns.txt lists them.
t=0.5
: > "$T/turns.txt"
place() {  # place NAME GAP_AFTER: NAME.wav padded to start at $t; then t = its end + GAP_AFTER
  sox -D "$T/$1.wav" "$T/pad_$1.wav" pad "$t" 0
  end=$(echo "$t + $(len "$T/$1.wav")" | bc -l)
  printf '%s %.3f %.3f\n' "$(echo "$1" | cut -c1)" "$t" "$end" >> "$T/turns.txt"
  t=$(echo "$end + $2" | bc -l)
}
place a1 0.25
place p1 0.3
place a2 0.2
place p2 0.4
place a3 1.5
sox -D -m "$T/pad_a1.wav" "$T/pad_a2.wav" "$T/pad_a3.wav" -b 16 "$T/agent.wav"
sox -D -m "$T/pad_p1.wav" "$T/pad_p2.wav" -b 16 "$T/partner.wav"
# The turns do not overlap, so -m only adds silence to speech; both files end at $t.
mkdir -p "$OUT"
for w in agent partner; do
  sox -D "$T/$w.wav" "$OUT/dialogue_$w.wav" pad 0 5 trim 0 "$t"
done
sed -e 's/^a/agent/' -e 's/^p/partner/' "$T/turns.txt" > "$OUT/dialogue_turns.txt"
echo "dialogue: $(len "$OUT/dialogue_agent.wav") s, $(len "$OUT/dialogue_partner.wav") s"
