#!/usr/bin/env bash
# The README's run command: installs what is missing, builds (Release), and runs the main job
# on its defaults. Until the daemon exists that is `behave features` on the bundled sample
# speech, with a summary; the CSV lands in build/sample.features.csv.
set -euo pipefail
cd "$(dirname "$0")/.."

bash scripts/setup.sh
cmake --preset release >/dev/null
cmake --build --preset release --parallel "$(nproc)"

sample=models/samples/libri_sense_and_sensibility.wav
echo
echo "+ build/bin/behave features $sample -o build/sample.features.csv"
build/bin/behave features "$sample" -o build/sample.features.csv
echo
echo "First rows (frame, time, then 27 features):"
head -n 4 build/sample.features.csv | cut -c1-160
