"""exo_controller: joint control laws, single-joint softening and smoothing, cable allocation.

Control side (paper 001, paper 002 Eq. 11): `Vsdh` (Eq. 19 / 51) with `PlaneConstraint`,
`PdGravity`, `ComputedTorque`, `PositionStream`, `VirtualSpringDamper` (Eqs. 1-5), HTF
smoothing (Eqs. 7-9), `JointTrajectoryReference`, and `JointControlLoop`, the per-cycle logic
of the joint_controller node. The cable allocator's names are re-exported when present.
"""
from .computed_torque import ComputedTorque
from .errors import ControllerError, ControllerInputError
from .htf import HTF_STEPS, HtfSmoother, htf_argument, htf_arguments, htf_fraction, htf_interval, htf_ramp
from .joint_control import (PARAMETERS, GoalInput, JointCommand, JointControlLoop, Law,
                            LoopParams, Mode, RejectedInput, StateInput, TrajectoryInput,
                            load_loop_params)
from .pd_gravity import PdGravity
from .position_stream import PositionCommand, PositionStream
from .reference import JointTrajectoryReference, ReferenceSample
from .safety import HoldLaw, clamp_effort, clamp_position, clamp_velocity, sampled_damping
from .vsd import VirtualSpringDamper, VsdParams, simulate_vsd_joint, vsd_transfer_function
from .vsdh import LAMBDA_MODES, PlaneConstraint, Vsdh, VsdhTerms

__all__ = [
    'ComputedTorque', 'ControllerError', 'ControllerInputError',
    'HTF_STEPS', 'HtfSmoother', 'htf_argument', 'htf_arguments', 'htf_fraction', 'htf_interval',
    'htf_ramp',
    'GoalInput', 'JointCommand', 'JointControlLoop', 'Law', 'LoopParams', 'Mode',
    'RejectedInput', 'StateInput', 'TrajectoryInput', 'PARAMETERS', 'load_loop_params',
    'PdGravity', 'PositionCommand', 'PositionStream', 'JointTrajectoryReference',
    'ReferenceSample', 'HoldLaw', 'clamp_effort', 'clamp_position', 'clamp_velocity',
    'sampled_damping',
    'VirtualSpringDamper', 'VsdParams', 'simulate_vsd_joint', 'vsd_transfer_function',
    'LAMBDA_MODES', 'PlaneConstraint', 'Vsdh', 'VsdhTerms',
]



def _reexport_allocator() -> None:
    """The cable allocator's names (helper modules), when they import; never shadowing a law."""
    import importlib
    for module in ('tension', 'feasibility', 'reaction'):
        try:
            mod = importlib.import_module(f'{__name__}.{module}')
        except Exception:  # a missing or broken allocator module must not break the laws
            continue
        for name in getattr(mod, '__all__', ()):
            if name not in globals():
                globals()[name] = getattr(mod, name)
                __all__.append(name)


_reexport_allocator()
