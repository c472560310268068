"""Pose sensor: the true pose plus a constant bias and seeded Gaussian noise, per channel.

For channel c in (x, y, theta) over communication step k, [t_k, t_{k+1})::

    c_meas = c + bias_c + sigma_c n_c(k),     n_c(k) ~ N(0, 1)

n_c(k) is a pure function of (seed, channel, k): a counter-based generator, so
the same seed gives the same bytes whatever else runs in the process, however
often the outputs are read, and on any platform.  With bias_c = sigma_c = 0 the
output is the input itself (not ``c + 0.0``, which would turn -0.0 into 0.0):
a pass-through, bit for bit.

The generator, fully specified:

* 64-bit words from SplitMix64's finaliser (Steele, Lea, Flood 2014, as in
  Java's SplittableRandom), chained over the key:
  ``w = mix(mix(mix(mix(seed) ^ channel) ^ k) ^ j)``, j = 0, 1, 2, ... the
  draws within one sample; all arithmetic modulo 2^64.
* uniforms in [0, 1): ``(w >> 11) * 2^-53``, exact in binary64.
* normals by Marsaglia's polar method: u, v = 2 U1 - 1, 2 U2 - 1 from draws
  j = 2i, 2i + 1; reject until 0 < q = u^2 + v^2 < 1; n = u sqrt(-2 ln q / q).
  (v's normal is not used, so each sample depends on its own key only.)
* ln is computed here from frexp, +, -, *, / only (an atanh series), and sqrt
  is correctly rounded by IEEE 754, so no platform libm enters the samples:
  ``math.log`` and ``random.gauss`` (which uses log, cos, sin of the C library)
  can differ in the last bit between C libraries.

Plain floats, ints and the ``math`` module only: this file is bundled into every FMU.
"""
import math

_MASK = (1 << 64) - 1
_LN2 = 0.6931471805599453
_TWO_M53 = 2.0 ** -53

#: Channel numbers in the generator's key.
CHANNELS = {"x": 0, "y": 1, "theta": 2}


def mix64(z):
    """SplitMix64's output function: one 64-bit word from another (mod 2^64)."""
    z = (z + 0x9E3779B97F4A7C15) & _MASK
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
    return z ^ (z >> 31)


def uniform(seed, channel, k, j):
    """U(0, 1) draw j of sample k on ``channel``, a multiple of 2^-53 in [0, 1)."""
    w = mix64(mix64(mix64(mix64(seed & _MASK) ^ channel) ^ (k & _MASK)) ^ j)
    return (w >> 11) * _TWO_M53


def log(q):
    """Natural logarithm of q > 0 from basic arithmetic only, to within about 1e-16 relative.

    q = m 2^e with m in [1/sqrt 2, sqrt 2) (``math.frexp``, exact, then one
    doubling); ln m = 2 atanh(z), z = (m - 1)/(m + 1), |z| < 0.172, by its
    series 2 (z + z^3/3 + ... + z^25/25): the first term left out is below
    1e-21 of the sum.
    """
    m, e = math.frexp(q)
    if m < 0.7071067811865476:        # keep m in [1/sqrt 2, sqrt 2): |z| < 0.172
        m *= 2.0
        e -= 1
    z = (m - 1.0) / (m + 1.0)
    z2 = z * z
    total = 0.0
    for n in range(25, 0, -2):        # Horner, from the smallest term
        total = total * z2 + 1.0 / n
    return 2.0 * z * total + e * _LN2


def normal(seed, channel, k):
    """The N(0, 1) sample for step k on ``channel`` (Marsaglia's polar method)."""
    i = 0
    while True:
        u = 2.0 * uniform(seed, channel, k, 2 * i) - 1.0
        v = 2.0 * uniform(seed, channel, k, 2 * i + 1) - 1.0
        q = u * u + v * v
        if 0.0 < q < 1.0:
            return u * math.sqrt(-2.0 * log(q) / q)
        i += 1


def offset(seed, channel, k, bias, sigma):
    """bias + sigma n(k): what the sensor adds to the channel over step k."""
    if sigma == 0.0:
        return bias
    return bias + sigma * normal(seed, channel, k)


def measure(value, added):
    """The measured value: ``value`` itself when nothing is added (keeps -0.0), else value + added."""
    return value if added == 0.0 else value + added
