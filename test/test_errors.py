"""The error hierarchy: every error crosses a process boundary as itself (pickle, a real pool)."""

from concurrent.futures import ProcessPoolExecutor
import pickle

import pytest

from vdc_mm_control import errors

CASES = [
    errors.VdcMmError('plain'),
    errors.ConfigurationError('bad setting', param='ee_frame'),
    errors.ModelError('no joint arm_joint_9'),
    errors.GainError('lambda: values must be > 0', param='lambda'),
    errors.PlanningError('cannot plan'),
    errors.InvalidWaypointsError('coincident points', index=2),
    errors.UnreachableWaypointError(1, 'beyond the reach', (1.0, 2.0, 0.5)),
    errors.JointLimitError('arm_joint_2', 'velocity', 1.25, 3.1, 2.0, index=1),
    errors.MessageError('3 names, 2 positions'),
    errors.StartupError('no servo on /dev/ttyUSB0'),
    errors.ParameterError('control_rate', 'must be > 0, got -5.0'),
]


def _raise(err):
    raise err


@pytest.mark.parametrize('err', CASES, ids=[type(e).__name__ for e in CASES])
def test_an_error_survives_pickling_with_its_message_and_attributes(err):
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is type(err) and str(back) == str(err)
    assert back.__dict__ == err.__dict__


def test_an_error_raised_in_a_worker_process_reaches_the_caller_as_itself():
    # Before: ParameterError(name, reason) could not be unpickled and broke the whole pool.
    with ProcessPoolExecutor(1) as pool:
        future = pool.submit(_raise, errors.ParameterError('joints', 'expected 3 names'))
        with pytest.raises(errors.ParameterError, match="parameter 'joints': expected 3") as info:
            future.result(timeout=60)
    assert info.value.name == 'joints' and info.value.reason == 'expected 3 names'
