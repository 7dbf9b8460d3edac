"""Small statistics shared by sweeps, ``netsim compare`` and the paper's reproduction."""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import TypedDict

import numpy as np


def mean_ci(values: Sequence[float] | np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
    """(mean, low, high): the mean and its two-sided Student-t confidence interval.

    NaNs are dropped; with fewer than two values the interval is (nan, nan).
    """
    from scipy import stats  # scipy.stats costs ~0.4 s to import: only when asked

    a = np.asarray(values, dtype=np.float64)
    a = a[~np.isnan(a)]
    if len(a) == 0:
        return math.nan, math.nan, math.nan
    m = float(a.mean())
    if len(a) < 2:
        return m, math.nan, math.nan
    half = float(stats.t.ppf(0.5 + level / 2, len(a) - 1) * a.std(ddof=1) / math.sqrt(len(a)))
    return m, m - half, m + half


BOOTSTRAP_SEED = 20240917  # fixed: the same differences always give the same bootstrap interval
BOOTSTRAP_RESAMPLES = 9999
BOOTSTRAP_MIN_N = 10  # fewer pairs: no bootstrap interval (it under-covers; the t interval holds)


class PairedStats(TypedDict):
    """What :func:`paired_stats` returns (see there for each entry's meaning)."""

    n: int
    mean_diff: float
    sd_diff: float
    ci_low: float
    ci_high: float
    boot_low: float
    boot_high: float
    boot_method: str
    p_value: float
    p_wilcoxon: float
    effect_size: float


def paired_stats(d: Sequence[float] | np.ndarray, level: float = 0.95) -> PairedStats:
    """Statistics of paired differences ``d = value - baseline`` (one per seed).

    - ``mean_diff``, ``sd_diff``: mean and sample standard deviation (ddof = 1);
    - ``ci_low``, ``ci_high``: the two-sided Student-t interval of the mean, at ``level``;
    - ``boot_low``, ``boot_high``: a bootstrap interval of the mean (``scipy.stats.bootstrap``,
      one sample, :data:`BOOTSTRAP_RESAMPLES` resamples, a generator seeded with
      :data:`BOOTSTRAP_SEED`, so deterministic), BCa. ``boot_method`` says what was given:
      ``"BCa"``; ``"none"`` when every difference is equal (the interval is then that value);
      ``"none (n < 10)"`` below :data:`BOOTSTRAP_MIN_N` pairs; ``"none (BCa undefined)"``
      (NaN bounds) where BCa's bias or acceleration is undefined;
    - ``p_value``: two-sided one-sample t-test of mean(d) = 0, i.e. the paired t-test;
    - ``p_wilcoxon``: two-sided Wilcoxon signed-rank test (``scipy.stats.wilcoxon``, zero
      differences dropped, exact for small samples); 1.0 when every difference is 0;
    - ``effect_size``: Cohen's d_z = mean(d) / sd(d); 0 when every difference is 0.

    When every difference equals the same non-zero value, sd is 0: the t interval is that
    value, ``p_value`` is 0 and ``effect_size`` is NaN (undefined). With fewer than two
    finite differences, or any NaN, everything but ``n`` and ``mean_diff`` is NaN.
    """
    from scipy import stats

    a = np.asarray(d, dtype=np.float64).ravel()
    n = len(a)
    nan = math.nan
    m = float(a.mean()) if n else nan
    sd = ci_low = ci_high = boot_low = boot_high = p_t = p_w = dz = nan
    boot_method = "none"
    if n >= 2 and np.all(np.isfinite(a)):
        sd = float(a.std(ddof=1))
        if np.all(a == a[0]):  # every difference equal: no spread to test against
            sd = 0.0
            ci_low = ci_high = boot_low = boot_high = m
            p_t = 1.0 if m == 0.0 else 0.0
            dz = 0.0 if m == 0.0 else nan
        else:
            half = float(stats.t.ppf(0.5 + level / 2, n - 1)) * sd / math.sqrt(n)
            ci_low, ci_high = m - half, m + half
            with warnings_off():
                p_t = float(stats.ttest_1samp(a, 0.0).pvalue)
            dz = m / sd
            # below BOOTSTRAP_MIN_N the bootstrap interval covers far less than its level
            # (normal differences: BCa 95 % covers 75 % at n = 3, 85 % at 5, 90 % at 10)
            if n < BOOTSTRAP_MIN_N:
                boot_method = f"none (n < {BOOTSTRAP_MIN_N})"
            else:
                boot_low, boot_high = _bootstrap(a, level)
                boot_method = "BCa"
                if not (math.isfinite(boot_low) and math.isfinite(boot_high)):
                    boot_low = boot_high = nan
                    boot_method = "none (BCa undefined)"
        p_w = _wilcoxon(a)
    return PairedStats(
        n=n,
        mean_diff=m,
        sd_diff=sd,
        ci_low=ci_low,
        ci_high=ci_high,
        boot_low=boot_low,
        boot_high=boot_high,
        boot_method=boot_method,
        p_value=p_t,
        p_wilcoxon=p_w,
        effect_size=dz,
    )


def _wilcoxon(a: np.ndarray) -> float:
    from scipy import stats

    if not np.any(a != 0.0):
        return 1.0
    with warnings_off():
        return float(stats.wilcoxon(a).pvalue)  # zero differences dropped (zero_method="wilcox")


def _bootstrap(a: np.ndarray, level: float) -> tuple[float, float]:
    """The BCa bootstrap interval of the mean (scipy's default method), NaN where undefined."""
    from scipy import stats

    rng = np.random.default_rng(BOOTSTRAP_SEED)
    try:
        with warnings_off():
            res = stats.bootstrap(
                (a,),
                np.mean,
                n_resamples=BOOTSTRAP_RESAMPLES,
                confidence_level=level,
                rng=rng,
                vectorized=True,
            )
    except ValueError:  # a sample the method cannot handle
        return math.nan, math.nan
    ci = res.confidence_interval
    return float(ci.low), float(ci.high)


@contextmanager
def warnings_off() -> Iterator[None]:
    """Silence scipy's warnings (small or tied samples): the results say what they are."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield
