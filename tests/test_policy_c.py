"""policy.h compiled with gcc agrees with the Python policy (interpolation and slew)."""
import dataclasses
import shutil
import subprocess

import numpy as np
import pytest

from cvtplan.ocp.controllers.policy import Policy
from cvtplan.parameters import paper_preset

GCC = shutil.which("gcc") or ("/usr/bin/gcc" if shutil.os.path.exists("/usr/bin/gcc") else None)
pytestmark = pytest.mark.skipif(GCC is None, reason="no C compiler (gcc) on this machine")

HARNESS = r"""
#include <stdio.h>
#include "policy.h"
int main(void)
{
    char op;
    float a, b, c;
    float r = 1.0f;
    while (scanf(" %c %f %f %f", &op, &a, &b, &c) == 4) {
        if (op == 'r') printf("%.9g %d\n", (double)cvt_policy_ratio(a, b), cvt_policy_drivable(a, b));
        else { r = cvt_policy_slew(r, cvt_policy_ratio(a, b), c, 0.0f); printf("%.9g\n", (double)r); }
    }
    return 0;
}
"""


@pytest.fixture(scope="module", params=[float("inf"), 0.5], ids=["no-rate-limit", "rate-0.5"])
def built(request, tmp_path_factory):
    p = paper_preset()
    p = p.replace(cvt=dataclasses.replace(p.cvt, max_ratio_rate_per_s=request.param))
    pol = Policy.build(p)
    d = tmp_path_factory.mktemp("c")
    (d / "policy.h").write_text(pol.to_c_header())
    (d / "h.c").write_text(HARNESS)
    subprocess.run([GCC, "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-O2", "-o", str(d / "h"),
                    str(d / "h.c")], check=True, capture_output=True)
    return pol, d


def _run(exe, lines):
    out = subprocess.run([str(exe)], input="".join(lines), capture_output=True, text=True, check=True).stdout
    return [line.split() for line in out.splitlines() if line.strip()]


def _f32(x):
    return np.asarray(x, dtype=np.float32).astype(float)


def test_interpolation_agrees_at_10000_random_points(built):
    pol, d = built
    rng = np.random.default_rng(7)
    v = _f32(rng.uniform(-0.5, pol.speeds_m_s[-1] * 1.1, 10_000))   # some outside the grid
    f = _f32(rng.uniform(pol.forces_N[0] * 1.5, pol.forces_N[-1] * 1.1, 10_000))
    rows = _run(d / "h", [f"r {float(a)!r} {float(b)!r} 0\n" for a, b in zip(v, f, strict=True)])
    rc = np.array([float(r[0]) for r in rows])
    dc = np.array([r[1] == "1" for r in rows])
    rp = pol.ratio_at(v, f)
    assert rc.size == 10_000
    assert np.max(np.abs(rc / rp - 1)) < 1e-6
    assert np.array_equal(dc, pol.drivable_at(v, f))


def test_slew_agrees_over_a_10000_step_sequence(built):
    """The C controller runs free over a drive (its own state), the Python one beside it."""
    pol, d = built
    rng = np.random.default_rng(3)
    dt = _f32(rng.uniform(0.001, 0.05, 10_000))
    t = np.cumsum(dt)
    v = _f32(np.clip(2.0 + 1.8 * np.sin(t / 7.0), 0.0, None))
    f = _f32(300.0 + 500.0 * np.sin(t / 3.0) + rng.normal(0, 30, t.size))
    rows = _run(d / "h", [f"s {float(a)!r} {float(b)!r} {float(c)!r}\n" for a, b, c in zip(v, f, dt, strict=True)])
    rc = np.array([float(r[0]) for r in rows])
    r, rp = 1.0, []
    for a, b, c in zip(v, f, dt, strict=True):
        r = float(pol.slew(r, pol.ratio_at(a, b), c))
        rp.append(r)
    rp = np.array(rp)
    assert np.max(np.abs(rc / rp - 1)) < 1e-6
    if np.isfinite(pol.max_ratio_rate_per_s):
        steps = np.abs(np.diff(np.concatenate([[1.0], rc])))
        ulp = 2.0 ** -22   # float spacing of ratios in [1, 2): the C state rounds to it
        assert np.all(steps <= pol.max_ratio_rate_per_s * dt + ulp)
        assert np.any(steps >= pol.max_ratio_rate_per_s * dt - ulp)  # the limit did bind


def test_header_needs_no_library(built, tmp_path):
    """No #include and no external symbol: it builds freestanding, nothing left undefined."""
    pol, d = built
    text = (d / "policy.h").read_text()
    assert "#include" not in text and "malloc" not in text
    (tmp_path / "u.c").write_text('#include "policy.h"\nfloat use(float v, float f, float r, float dt)'
                                  '{ return cvt_policy_slew(r, cvt_policy_ratio(v, f), dt, 0.1f); }\n')
    subprocess.run([GCC, "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-ffreestanding", "-O2", "-c",
                    "-I", str(d), "-o", str(tmp_path / "u.o"), str(tmp_path / "u.c")], check=True, capture_output=True)
    nm = shutil.which("nm")
    if nm:
        undefined = subprocess.run([nm, "-u", str(tmp_path / "u.o")], capture_output=True, text=True).stdout
        assert undefined.strip() == ""
