"""The estimation engine that method ``refined``, the planner and the lab share: the reprojection model and its
Jacobian (:mod:`.model`), Levenberg-Marquardt (:mod:`.lm`) on the block normal equations
(:mod:`.normal_equations`), robust losses (:mod:`.robust`), triangulation, covariances and the Cramér-Rao bound
(:mod:`.uncertainty`), and variance components (:mod:`.variance_components`). It imports nothing else of the
solvers."""
