# Surviving mutants that cannot change any result of the code, each with the reason.
# The driver (mutation/run.py) counts a surviving mutant as "listed as equivalent" when module,
# operator and the stripped source line of the mutation match an entry (optionally also the
# definition, i.e. the enclosing function, and the column). module '*' matches any module (code that
# moves between modules keeps its entry). Operators without a provider prefix are cosmic-ray's core/.
# Add an entry only with a reason a reviewer can check; a mutant that changes a result, however
# slightly, is a missing test, not an equivalent.

- module: allocation
  operator: NumberReplacer
  line: at_lo = tuple(low.nonzero()[0].tolist())
  reason: >-
    nonzero() of a 1-D mask returns a 1-tuple, so index -1 (0 - 1) is the same element as 0; index 1
    raises and is killed.
- module: allocation
  operator: NumberReplacer
  line: at_hi = tuple(high.nonzero()[0].tolist())
  reason: same as at_lo - index -1 of a 1-tuple is index 0.
- module: allocation
  operator: ReplaceComparisonOperator_GtE_Gt
  line: 'if len(self._workspaces) >= 8:'
  reason: >-
    cache size - keeping 9 workspaces instead of 8 changes memory only; a dropped workspace is rebuilt
    cold and gives the same answers.
- module: allocation
  operator: NumberReplacer
  line: keep = np.zeros(0, dtype=int)
  reason: >-
    dead initial value - every allocation problem has at least one wrench row (AllocationProblem
    refuses d < 1), so keep is always reassigned from the QR pivots before use.
- module: wrench
  operator: ReplaceComparisonOperator_Lt_LtE
  line: a = np.where(ci > 0, fmin / ci, np.where(ci < 0, fmax / ci, -np.inf))
  reason: >-
    ci == 0 is inside the |ci| <= tol band (tol >= 0), whose entries are overwritten two lines later,
    so the value chosen for ci == 0 is never used.
- module: wrench
  operator: ReplaceComparisonOperator_Lt_LtE
  line: b = np.where(ci > 0, fmax / ci, np.where(ci < 0, fmin / ci, np.inf))
  reason: same as the lower bound - the entries with ci == 0 are overwritten by the |ci| <= tol branch.
- module: wrench
  operator: ReplaceComparisonOperator_Gt_GtE
  line: a = np.where(ci > 0, fmin / ci, np.where(ci < 0, fmax / ci, -np.inf))
  reason: ci == 0 lies in the |ci| <= tol band, overwritten two lines later.
- module: wrench
  operator: ReplaceComparisonOperator_Gt_GtE
  line: b = np.where(ci > 0, fmax / ci, np.where(ci < 0, fmin / ci, np.inf))
  reason: ci == 0 lies in the |ci| <= tol band, overwritten two lines later.
- module: wrench
  operator: ReplaceComparisonOperator_NotEq_Gt
  line: 'if np.ndim(g.lengths) != 1:'
  reason: >-
    cable lengths have shape (..., n), so their ndim is at least 1 and "!= 1" and "> 1" agree.
- module: wrench
  operator: ReplaceComparisonOperator_Eq_GtE
  line: "if formulation == 'statics':"
  reason: >-
    formulation was checked to be 'statics' or 'paper' above, and 'paper' >= 'statics' is False, so
    ">=" selects exactly what "==" does.
- module: wrench
  operator: ReplaceUnaryOperator_Delete_USub
  line: a = np.where(ci > 0, fmin / ci, np.where(ci < 0, fmax / ci, -np.inf))
  reason: >-
    the last branch is taken only for ci == 0 (ci is finite), which lies in the |ci| <= tol band that
    is overwritten two lines later.
- module: allocation
  operator: ReplaceComparisonOperator_Eq_LtE
  line: 'if code == _OK and not self._acceptable(ws, x, b):'
  reason: >-
    the result codes are _OK = 0, _INFEASIBLE = 1 and _FAILED = 2, so "code <= _OK" holds exactly when
    "code == _OK" does.
- module: aws
  operator: ReplaceBinaryOperator_Add_Div
  line: 'per_config = 8 * m + 9 * comb(m, 2) + comb(m, 3) + 3  # doubles of one _MarginWorkspace column'
  reason: >-
    chunk length only (memory per chunk); the margins do not depend on how a batch is chunked (tested:
    batched equals looped across chunks and shapes).
- module: aws
  operator: ReplaceBinaryOperator_Mul_Add
  line: 'per_config = 8 * m + 9 * comb(m, 2) + comb(m, 3) + 3  # doubles of one _MarginWorkspace column'
  reason: chunk length only; the margins do not depend on the chunking.
- module: aws
  operator: NumberReplacer
  line: '@lru_cache(maxsize=64)'
  reason: cache size - the cached index tables are the same whether 64 or 65 shapes are kept.
- module: aws
  operator: RemoveDecorator
  line: '@lru_cache(maxsize=64)'
  reason: >-
    without the cache the index tables are rebuilt on each call, equal to the cached ones (read-only
    either way): slower, same results.
- module: aws
  operator: NumberReplacer
  line: 'chunk: int = 2048) -> np.ndarray:'
  reason: default chunk length only; the margins do not depend on the chunking.
- module: aws
  operator: ReplaceComparisonOperator_Eq_GtE
  line: 'sub[sub == np.inf] = -np.inf      # rank <= 1 (no facet at all): no usable AWS'
  reason: no float is greater than inf, so ">= inf" and "== inf" select the same entries.
- module: aws
  operator: ReplaceComparisonOperator_LtE_NotEq
  line: 'if lo.ndim <= 1 and hi.ndim <= 1:'
  reason: >-
    1-D upper bounds then take the per-configuration path, which broadcasts them to every
    configuration: same margins (and errors), only slower.
- module: aws
  operator: NumberReplacer
  line: triple_start = tuple(comb(c, 3) for c in range(m + 1))
  reason: >-
    one more table entry at the end - _facets reads triple_start[k] and triple_start[k + 1] for
    k < m only, so entry m + 1 is never read.
- module: aws
  operator: AddNot
  line: 'if batch <= _SMALL_BATCH:'
  reason: >-
    _facets_small and _facets compute the same facet data (the gather-based and the blocked colex
    layout of the same determinants); which one a batch size takes is a speed choice (tested: batched
    margins equal single-pose margins across chunk and batch sizes).
- module: aws
  operator: AddNot
  line: 'if 8 * cand.size > batch:  # many candidates (e.g. the zero wrench on a vertex): full reductions'
  reason: >-
    both branches take the same maxima over the same candidate columns (reduce all columns then
    select, or select then reduce); the choice is a speed one.
- module: aws
  operator: NumberReplacer
  line: rank = int(np.linalg.matrix_rank(centred, tol=tol)) if len(pts) > 1 else 0
  reason: >-
    the rank of a single distinct image is only compared with 3 (rank < 3: degenerate), so 0 and -1
    take the same branch; +1 is also < 3.
- module: aws
  operator: NumberReplacer
  line: key = np.round(np.column_stack([normals, offsets / scale]) * 1e8).astype(np.int64)
  reason: >-
    quantum of the coplanarity key that merges qhull triangles into facets: coplanar triangles agree
    to round-off (~1e-15), far inside either quantum (1e-8 or 1/(1e8 + 1)), and distinct facets of
    an AWS differ by far more; the key is never on a rounding edge for a real facet.
- module: aws
  operator: ReplaceComparisonOperator_LtE_Eq
  line: 'shared = np.ndim(lower) <= 1 and np.ndim(upper) <= 1   # one bound row for every pose of the batch'
  reason: >-
    scalar (0-D) bounds then take the per-configuration path, which broadcasts them to every
    configuration: same margins (and errors), only slower.
- module: allocation
  operator: NumberReplacer
  line: columns = tuple(f'x{i}' for i in range(held.shape[0]))
  reason: >-
    held is 1-D (the previous command, shape (m,), or zeros(0)), so shape[-1] is shape[0]; shape[1]
    raises and is killed.
- module: allocation
  operator: ReplaceComparisonOperator_Eq_LtE
  line: 'if code == OK and i:'
  reason: >-
    the result codes are OK = 0, INFEASIBLE = 1 and FAILED = 2, so "code <= OK" holds exactly when
    "code == OK" does.
- module: argcheck
  operator: NumberReplacer
  line: v = v.reshape(-1)
  reason: >-
    numpy's reshape reads any negative size as the one unknown dimension, so reshape(-2) is
    reshape(-1): the same flat view; reshape(0) raises and is killed.
- module: '*'
  operator: NumberReplacer
  line: i = int(np.argmin(np.min(lengths.reshape(-1, robot.n_cables), axis=0)))
  reason: >-
    numpy's reshape reads any negative size as the one unknown dimension (numpy 1.26 and 2.x alike),
    so reshape(-2, n) is reshape(-1, n); reshape(0, n) raises and is killed.
- module: aws
  operator: NumberReplacer
  line: 'if m < 2 or np.any(lo > hi):'
  definition: zonotope_halfspaces
  reason: >-
    for m = 1 the general path finds no pair of generators, so no facet normal, and returns the same
    empty (0, 3), (0,) half-spaces as the early return (tested: one generator gives no facets).
- module: qp_backends
  operator: ReplaceComparisonOperator_Lt_LtE
  line: 'if flag < 0:'
  definition: daqp_persistent
  reason: >-
    daqp's Model.setup returns 1 on success and a negative code on failure (its exit flags), never 0,
    so "flag <= 0" and "flag < 0" refuse the same setups.
- module: pose_control
  operator: ReplaceComparisonOperator_Gt_NotEq
  line: 'if np.any(gains.ki > 0) and scale >= 1.0:'
  reason: >-
    PoseGains refuses a negative ki (nonnegative, ConfigError), so an entry of ki is != 0 exactly
    when it is > 0.
- module: allocation_loop
  operator: ReplaceComparisonOperator_NotEq_Gt
  line: 'if t != t:   # NaN: no target yet'
  reason: >-
    unreachable with a NaN target - the loop returns before this when there is no estimate, and the
    first estimate gives every active slider without a target its measured position (tested: a slider
    activated before any estimate takes its measured position as target), so t is never NaN here.
- module: wrench
  operator: ReplaceComparisonOperator_Eq_LtE
  line: source, fmt = _kernel_source(robot, self.frame == 'platform')
  reason: >-
    the frame was checked to be 'world' or 'platform' just before, and 'world' <= 'platform' is False
    while 'platform' <= 'platform' is True: the same flag for both frames.
- module: allocation_loop
  operator: ReplaceComparisonOperator_Eq_LtE
  line: 'if not math.isfinite(v) or v < 0 or (positive and v == 0):'
  definition: __post_init__
  reason: >-
    a negative v is refused by "v < 0" before this test, so here v >= 0 (or NaN, refused by isfinite
    first) and "v <= 0" holds exactly when "v == 0".
- module: allocation_loop
  operator: ReplaceComparisonOperator_Eq_LtE
  line: 'if now == ACTIVE and was != ACTIVE:'
  reason: >-
    a slider status is one of 'active', 'passive', 'locked' (the robot refuses any other); both others
    sort after 'active', so "now <= 'active'" holds exactly when "now == 'active'".
- module: allocation_loop
  operator: ReplaceComparisonOperator_Gt_GtE
  line: acc[j] = -amax if a < -amax else (amax if a > amax else a)
  reason: where a equals amax, "a >= amax" gives amax and "a > amax" gives a, the same value.
- module: qp_backends
  operator: ReplaceComparisonOperator_Gt_NotEq
  line: 'if not np.any(viol > 0.0):'
  definition: closed_form_solution
  reason: >-
    viol holds 0 or a violation above bound_tol (>= 0) divided by a positive span, so no entry is
    negative or NaN and "!= 0" selects the entries "> 0" does.
- module: wrench
  operator: ReplaceComparisonOperator_Eq_LtE
  line: '"modelled (use formulation ''statics'')" if formulation == ''paper'' else'
  definition: check_drivable_slider_accel
  reason: >-
    formulation is 'statics' or 'paper' (checked where the Jacobian is built); 'statics' sorts after
    'paper', so "<= 'paper'" holds exactly when "== 'paper'" does.
- module: wrench
  operator: NumberReplacer
  line: acc = np.zeros(shape[:-1] + (robot.n_sliders,)) if slider_accel is None else \
  definition: effective_tension_bounds
  reason: >-
    without slider accelerations acc is all zeros; zeros of shape (k,) (shape[:-2] or shape[:0] of a
    single pose or a batch) broadcast against the batch exactly like zeros of shape (..., k): the same
    bounds.
- module: wrench
  operator: ReplaceComparisonOperator_Eq_LtE
  line: 'if status == ACTIVE:'
  definition: slider_equality_rows
  reason: >-
    locked sliders are skipped just above, so status is 'active' or 'passive'; 'passive' sorts after
    'active', so "<= 'active'" holds exactly when "== 'active'".
- module: wrench
  operator: NumberReplacer
  line: int(self.equality_sliders.max()) + 1 if self.equality_sliders.size else 0, exact=False)
  definition: equality_rhs
  column: 101
  reason: >-
    the 0 of "else 0" - with no slider rows the count is only a lower bound on the length of
    slider_accel (exact=False), and no length is below 0 or -1: both accept every length (an empty
    right-hand side either way).
- module: wrench
  operator: ReplaceComparisonOperator_Eq_LtE
  line: 'if k == 0:'
  definition: _kernel_source
  reason: k is the robot's number of sliders, never negative, so "k <= 0" holds exactly when "k == 0".
- module: aws
  operator: NumberReplacer
  line: pair_start = tuple(comb(b, 2) for b in range(m + 1))
  definition: _colex_tables
  column: 53
  reason: >-
    range(m + 2) only appends C(m + 1, 2) past the last block: pair_start is read at b < m only
    (the blocks of generators 0..m-1), so the tables in use are the same.
- module: aws
  operator: NumberReplacer
  line: lo, hi = lo[0], hi[0]
  definition: capacity_margin
  reason: >-
    shared bounds come from batched_bounds with an empty batch, shape (1, m): index -1 is row 0.
- module: kinematics
  operator: NumberReplacer
  line: it = 0
  definition: _levenberg_marquardt
  reason: >-
    dead initial value - forward_kinematics, the only caller, refuses max_iterations < 1, so the loop
    "for it in range(1, max_iterations + 1)" assigns it at least once before it is read.
