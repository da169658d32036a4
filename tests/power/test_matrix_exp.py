"""The network steps' matrix exponential: scipy's, loaded only when a step needs it."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import scipy.linalg

from usmdrive.power.matrix_exp import expm


def test_it_is_scipys_matrix_exponential() -> None:
    rng = np.random.default_rng(7)
    matrix = rng.normal(size=(5, 5)) + 1j * rng.normal(size=(5, 5))
    assert np.array_equal(expm(matrix), scipy.linalg.expm(matrix))


def test_the_power_chain_imports_without_scipy_linalg() -> None:
    # The envelope engine never calls expm: its start must not pay for scipy.linalg.
    code = (
        "import sys; import usmdrive.power, usmdrive.power.switch_exact; "
        "print('scipy.linalg' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
