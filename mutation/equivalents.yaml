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
