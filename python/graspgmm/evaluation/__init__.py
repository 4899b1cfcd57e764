"""The evaluation harness (paper, section IV and Table I): ``graspgmm evaluate MODEL``.

Modules: :mod:`~graspgmm.evaluation.queries` (queries and object-pose noise),
:mod:`~graspgmm.evaluation.baseline`, :mod:`~graspgmm.evaluation.closeness` (hand motion,
continuity, variety), :mod:`~graspgmm.evaluation.validation` (the validated baseline),
:mod:`~graspgmm.evaluation.evaluate`,
:mod:`~graspgmm.evaluation.stats` and :mod:`~graspgmm.evaluation.report`. The grasps are judged
by :mod:`graspgmm.sim.judge`, the same judge generation uses.

Pipeline
--------
1. **Queries** (:func:`~graspgmm.evaluation.queries.sample_queries`). Query ``i`` draws from its
   own generator ``default_rng([seed, i])``: a direction ``u`` uniform on the sphere, a distance
   ``d`` uniform in ``[0.03, 0.50]`` m and an orientation uniform on SO(3) (``Rotation.random``).
   The palm position is the outermost point of the ray ``c + r u`` from the object's centre of mass
   ``c`` whose distance to the surface is ``d``, found by marching inward from ``r = R + d``
   (``R``: the largest vertex distance from ``c``) with steps of ``dist(r) - d`` (the distance is
   1-Lipschitz along the ray, so no crossing is skipped). Surface distances come from
   :class:`~graspgmm.evaluation.queries.SurfaceDistance`: a k-d tree over 20,000 surface samples
   bounds the distance from above, then exact point-triangle distances to every face whose bounding
   box is within that bound.
2. **Planning**: :meth:`graspgmm.Planner.plan_batch` with the object at the world origin
   (world = object frame); single :meth:`~graspgmm.Planner.plan` calls are timed through
   Python (timings are reported, never asserted).
3. **Baseline** (:class:`~graspgmm.evaluation.baseline.NearestGraspBaseline`): the training grasp
   nearest to the query in the model's normalized query space (position and encoded orientation),
   by an exact scan in the Rust core (:class:`graspgmm.NearestGrasps`).
4. **Execution** (:class:`graspgmm.sim.judge.Executor`), the generator's own judge:
   place the open hand at the palm pose with the output joints and the hand's pre-grasp joints,
   measure the clearance, close the fingers until contact
   (:meth:`graspgmm.sim.scene.Scene.close_fingers`), collect the contacts with the dataset's merge
   radius, and compute the Ferrari-Canny L1 epsilon with the dataset's friction model. Criteria:

   * *feasible*: the output joints are finite and within the hand's limits (out-of-limit
     outputs are clipped for the execution, so the other criteria are still measured);
   * *collision-free*: the open hand penetrates the object by at most ``max_penetration``
     (1 mm) at placement;
   * *force-closure*: epsilon > 0.

   Success is all three.
5. **Robust success**: the object's true pose differs from the one the grasp was planned for
   by a rotation about its centre of mass (uniform axis, angle ``N(0, sigma_rot)``) and a
   translation ``N(0, sigma_pos^2 I)``, drawn from ``default_rng([seed, i, 1])``, the same
   perturbation for both methods. The hand pose in the true object frame is
   ``T_noise^-1 * H``.
6. **Hand motion**: position distance and rotation angle from the query pose to the executed
   (nominal) pose, and the distance in the model's normalized query space, for both methods.
7. **Continuity and variety** (:mod:`~graspgmm.evaluation.closeness`, no simulation): each
   query's neighbour, 1 cm along a random direction and 5° about a random axis
   (``default_rng([seed, i, 2])``), is planned and looked up too; the summary gives how far the
   two grasps are (median, p95) and how often the component or the stored grasp switches. The
   variety is the number of distinct grasps the queries get (leader clustering at 5 mm and 5°).

Every per-query result depends only on ``seed`` and ``i``, never on the number of workers.

The light path, :func:`~graspgmm.evaluation.evaluate.planned_success`, runs steps 1, 2 and 4 for
the planner's nominal grasps only, with the same code, so its success rate equals
:func:`evaluate`'s on the same queries; :func:`graspgmm.selection.success_scores` measures every K
of a sweep with it, on one worker pool, to choose K by grasp success
(:func:`graspgmm.selection.fit_model_by_success`, ``graspgmm fit``'s default).
"""
