"""Testing aids for users' own suites: the pytest plugin with the ``usm_drive`` fixture
(:mod:`usmdrive.testing.plugin`) and Hypothesis strategies of valid and invalid SCPI
commands, garbage bytes and chunkings for fuzzing a host (:mod:`usmdrive.testing.strategies`)."""
