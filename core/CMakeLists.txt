# core/: small libraries, one idea each; dependencies point one way (README "Layout"):
#
#   common     one portable RNG, hashing, the strict JSON reader
#   behaviour  the constants (27 inputs, 28 outputs, 30 fps, 120-frame window), channels, the frame type
#   formats    OpenFace, Greta and JSON-lines: read and write
#   stream     one stream's chain: samples → features → windows → behaviour source → stitcher →
#              causal smoothing and blink → frames; post-processing
#   rules      the rule-based visual-prosody teacher (a behaviour source) and the listener's rules
#   conversation  partner streams, modes (speaking, listening, idle), expressivity (style)
#   infer      networks, bundles, the fast inference path (a behaviour source; LibTorch inside)
#   train      corpus reader, trainer, GAN step
#   eval       evaluation metrics, FGD, the evaluation protocol
#
# behaved links common … infer; only `behave` links train and eval.
foreach(lib IN ITEMS common behaviour formats stream rules conversation infer train eval)
  add_subdirectory(${lib})
endforeach()
