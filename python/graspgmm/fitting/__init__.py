"""Model learning (paper, sec. III.B): features, normalization, EM, the K sweep, export, plots.

The pipeline, from a :class:`~graspgmm.dataset.GraspDataset` to the model file the core loads:

1. :func:`~graspgmm.fitting.features.feature_matrix` — one row per grasp: palm position in the
   object frame (m), the palm orientation encoded by :func:`graspgmm.encode_orientation` (the
   planner's own code), then the model-output joints (rad).
2. :class:`~graspgmm.fitting.features.Normalization` — zero mean, unit variance per dimension
   (paper: "normalize the data so that all dimensions have a zero mean and a unit variance").
3. :func:`~graspgmm.fitting.em.fit_gmm` — scikit-learn's EM with full covariances, k-means
   initialization, a small covariance regularization and several restarts, seeded so that a run is
   reproducible bit for bit.
4. :func:`~graspgmm.fitting.em.sweep` — BIC and the 5-fold cross-validated held-out log-likelihood
   over a range of K (the paper's Fig. 3); :func:`~graspgmm.fitting.em.choose_k` picks K by a
   documented rule.
5. :func:`~graspgmm.fitting.export.to_model` — the fitted mixture as a :class:`graspgmm.GmmModel`
   (normalized parameters plus the normalization), with the fit's provenance in its metadata.

Orientation continuity
----------------------
The GMM must see orientations without jumps. Two sources of jumps exist:

* **The quaternion sign** (``q`` and ``-q`` are one rotation). Every encoding of the core is a
  function of the rotation matrix, not of the quaternion, so the sign never reaches the
  features: ``encode_orientation(q) == encode_orientation(-q)`` exactly (tested). No sign
  canonicalization is needed, in the fit or at query time.
* **The encoding's own cut.** ``rot6`` (two columns of the rotation matrix) is continuous on all of
  SO(3), so it has none; this is why it is the default. ``euler`` wraps at roll, yaw = ±π (and
  degenerates at pitch = ±π/2), ``axis_angle`` flips its axis at angle π and has an undefined axis
  at angle 0. For those two we deliberately do **not** unwrap or re-centre the angles: the planner
  encodes every query with the same core function in the object frame and has no place for a
  reference rotation, so data unwrapped relative to a reference would sit where no query is ever
  encoded. Instead the features are exactly the planner's encoding, a Gaussian never needs to model
  both sides of a cut as one blob as long as K is large enough, and
  :func:`~graspgmm.fitting.features.near_cut_fraction` measures how much of the data lies within
  10° of a cut; it is recorded in the model metadata (``orientation_near_cut``) and the CLI warns
  when it exceeds 5%. (Removing the cut for these encodings would need a reference rotation in the
  model file, a core change.)

Choosing K ---------- See :func:`~graspgmm.fitting.em.choose_k`. In short: BIC's argmin is
reported, as in the paper, but not trusted: on the Barrett datasets it picks far fewer components
than plan the most successful grasps. The default rule ``"auto"`` takes the largest K whose 5-fold
CV held-out log-likelihood is within one standard error of the best CV score: CV guards against
over-fitting, and among models CV cannot tell apart we prefer the larger one, because planned-grasp
success kept rising with K. The final arbiter is grasp success on held-out queries in the
simulator: ``choose_k(result.sweep, "scores", scores={K: success})`` over the models of the sweep
(:meth:`FitResult.model_for`), with the scores of :func:`graspgmm.selection.success_scores`.
``graspgmm fit`` does this by default (``--components success``,
:func:`graspgmm.selection.fit_model_by_success`); this package itself runs no simulation.
"""
