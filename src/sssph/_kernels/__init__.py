"""numba building blocks: the only place that knows SIMD or llvmlite.

``simd`` (the eight-lane vector type and its intrinsics), ``rows`` (row helpers inlined
into the operator kernels), ``blas`` (fused BLAS-1 loops of the Krylov solvers). Names
in this package are public to sssph.

Importing it sets ``GOMP_SPINCOUNT=10000`` unless set: numba's OpenMP workers spin about
300 000 times at each barrier by default, which on a machine shared with other
processes costs milliseconds per parallel region (benchmarks/README.md,
"GOMP_SPINCOUNT"); a shorter spin changes nothing on a quiet machine. It must happen
before the OpenMP runtime loads (numba's first parallel call); a user's own value wins.
"""

import os

os.environ.setdefault("GOMP_SPINCOUNT", "10000")
