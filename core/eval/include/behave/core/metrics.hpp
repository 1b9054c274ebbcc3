// Objective metrics of generated facial behaviour (evaluation.md §3–§4): KDE log-likelihood
// with cross-validated bandwidth, 2-component PCA, Fréchet distance (FGD on latents computed
// elsewhere), acceleration and jerk, velocity-histogram Hellinger distance, beat alignment,
// per-channel CCC/RMSE/Pearson, blink and AU-activation statistics, diversity; plus the small
// statistics helpers the report uses. Pure math: no I/O, no LibTorch, double precision inside.
//
// One header per family, all in namespace behave::core::metrics; this one includes them all:
//   metrics/statistics.hpp  types (Frame, Sequence …), subsampling, statistics helpers, and the
//                           conventions every metric function follows
//   metrics/kde_pca.hpp     §3.1 KDE log-likelihood, §3.2 PCA projection
//   metrics/frechet.hpp     symmetric linear algebra, §4.1 Fréchet distance
//   metrics/dynamics.hpp    §4.2 acceleration and jerk, §4.3 velocity-histogram Hellinger distance
//   metrics/beats.hpp       §4.4 beat alignment
//   metrics/agreement.hpp   §4.5 CCC, RMSE, Pearson
//   metrics/events.hpp      §4.6 blinks, §4.7 AU activation
//   metrics/diversity.hpp   §4.8 diversity, min-max normalisation, windows
//
// Thread safety: every function is pure (no globals, no hidden state) and may be called
// concurrently from any number of threads; an AgreementAccumulator is used by one thread at a time.
#pragma once

#include "behave/core/metrics/statistics.hpp"
#include "behave/core/metrics/kde_pca.hpp"
#include "behave/core/metrics/frechet.hpp"
#include "behave/core/metrics/dynamics.hpp"
#include "behave/core/metrics/beats.hpp"
#include "behave/core/metrics/agreement.hpp"
#include "behave/core/metrics/events.hpp"
#include "behave/core/metrics/diversity.hpp"
