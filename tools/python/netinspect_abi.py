"""ctypes mirror of the netinspect message ABI (shared_types/src/lib.rs).

Every struct is little-endian, naturally aligned, with explicit padding, so
ctypes' default layout equals Rust's #[repr(C)] layout. `check_abi.py`
compares these sizes and offsets with `netinspect abi --json`.

Service names: netinspect/<run>/<topic>, iceoryx2 prefix "ni_<run>_",
root path /dev/shm/ni/; the type names are in TYPE_NAMES.
"""
import ctypes as C

MAX_BEAMS = 512
MAX_BINS = 598
FRAME_DATA_LEN = MAX_BEAMS * MAX_BINS


class Header(C.Structure):
    _fields_ = [
        ("seq", C.c_uint64),
        ("stamp_ns", C.c_uint64),
        ("publish_ns", C.c_uint64),
        ("sent_mono_ns", C.c_uint64),
        ("source", C.c_uint32),
        ("pid", C.c_uint32),
    ]


class Tick(C.Structure):
    _fields_ = [("header", Header), ("tick_seq", C.c_uint64), ("sim_time_ns", C.c_uint64),
                ("flags", C.c_uint32), ("participants", C.c_uint32)]


class TickAck(C.Structure):
    _fields_ = [("header", Header), ("tick_seq", C.c_uint64), ("process", C.c_uint32), ("flags", C.c_uint32)]


class NavState(C.Structure):
    _fields_ = [("header", Header), ("position_ned_m", C.c_double * 3), ("roll_pitch_yaw_rad", C.c_double * 3),
                ("body_velocity_mps", C.c_double * 3), ("body_rate_radps", C.c_double * 3), ("depth_m", C.c_double)]


class GroundTruth(C.Structure):
    _fields_ = [("header", Header), ("position_ned_m", C.c_double * 3), ("roll_pitch_yaw_rad", C.c_double * 3),
                ("body_velocity_mps", C.c_double * 3), ("body_rate_radps", C.c_double * 3),
                ("body_velocity_rel_water_mps", C.c_double * 3), ("current_body_mps", C.c_double * 2),
                ("current_ned_mps", C.c_double * 2), ("tau_commanded", C.c_double * 4),
                ("tau_achieved", C.c_double * 4), ("thruster_force_n", C.c_double * 8),
                ("thruster_rpm", C.c_double * 8), ("thruster_saturated_mask", C.c_uint32),
                ("rejected_commands", C.c_uint32)]


class ForceCommand(C.Structure):
    _fields_ = [("header", Header), ("tau_surge_n", C.c_double), ("tau_sway_n", C.c_double),
                ("tau_heave_n", C.c_double), ("tau_yaw_nm", C.c_double), ("references_age_ns", C.c_uint64),
                ("saturated_mask", C.c_uint32), ("safe_hold", C.c_uint32)]


class References(C.Structure):
    _fields_ = [("header", Header), ("surge_mps", C.c_double), ("sway_mps", C.c_double), ("yaw_rad", C.c_double),
                ("depth_m", C.c_double), ("yaw_ref_rad", C.c_double), ("distance_error_m", C.c_double),
                ("heading_travelled_rad", C.c_double), ("phase", C.c_uint32), ("laps", C.c_uint32),
                ("rate_ratio", C.c_double), ("yaw_rate_radps", C.c_double), ("surge_accel_mps2", C.c_double),
                ("sway_accel_mps2", C.c_double), ("track_distance_m", C.c_double), ("track_alpha_rad", C.c_double),
                ("track_distance_rate_mps", C.c_double), ("track_alpha_rate_radps", C.c_double),
                ("track_cov_d_alpha", C.c_double * 3), ("track_centre_ned_m", C.c_double * 2),
                ("track_frame_seq", C.c_uint64), ("track_state", C.c_uint32), ("track_rejected", C.c_uint32),
                ("track_post_phase_rad", C.c_double)]


class NetMeasurement(C.Structure):
    _fields_ = [("header", Header), ("frame_seq", C.c_uint64), ("center_px", C.c_double * 2),
                ("center_m", C.c_double * 2), ("alpha_rad", C.c_double), ("distance_m", C.c_double),
                ("distance_corrected_m", C.c_double), ("gamma_rad", C.c_double), ("nearest_blob_px", C.c_double * 2),
                ("mse_px2", C.c_double), ("ping_pose", C.c_double * 4), ("stage_ns", C.c_uint64 * 8),
                ("valid", C.c_uint32), ("reason", C.c_uint32), ("n_points", C.c_uint32), ("n_blobs", C.c_uint32),
                ("pole_detected", C.c_uint32), ("n_poles", C.c_uint32), ("lm_iterations", C.c_uint32),
                ("ping_pose_valid", C.c_uint32), ("thesis_distance_m", C.c_double),
                ("post_phase_rad", C.c_double)]


class SonarFrame(C.Structure):
    """One ping, polar, range-major: data[bin * n_beams + beam]; azimuth positive to starboard."""
    _fields_ = [("header", Header), ("producer", C.c_uint8 * 32), ("n_beams", C.c_uint32), ("n_bins", C.c_uint32),
                ("range_start_m", C.c_double), ("range_step_m", C.c_double), ("sound_speed_mps", C.c_double),
                ("frequency_hz", C.c_double), ("vertical_fov_rad", C.c_double), ("pose_ned", C.c_double * 6),
                ("pose_valid", C.c_uint32), ("_pad", C.c_uint32), ("beam_azimuth_rad", C.c_float * MAX_BEAMS),
                ("data", C.c_uint8 * FRAME_DATA_LEN)]


class Health(C.Structure):
    _fields_ = [("header", Header), ("loop_name", C.c_uint8 * 16), ("period_ns", C.c_uint64),
                ("deadline_ns", C.c_uint64), ("activations", C.c_uint64), ("misses", C.c_uint64),
                ("jitter_p99_ns", C.c_uint64), ("exec_p99_ns", C.c_uint64), ("exec_max_ns", C.c_uint64),
                ("input_age_max_ns", C.c_uint64), ("rate_ratio", C.c_double), ("state", C.c_uint32),
                ("process", C.c_uint32)]


class DeadlineMiss(C.Structure):
    _fields_ = [("header", Header), ("name", C.c_uint8 * 16), ("bound_ns", C.c_uint64), ("measured_ns", C.c_uint64),
                ("kind", C.c_uint32), ("process", C.c_uint32)]


class MissionEvent(C.Structure):
    _fields_ = [("header", Header), ("text", C.c_uint8 * 64), ("value", C.c_double), ("code", C.c_uint32),
                ("process", C.c_uint32)]


class OperatorCommand(C.Structure):
    _fields_ = [("header", Header), ("id", C.c_uint64), ("depths_m", C.c_double * 8), ("kind", C.c_uint32),
                ("n_depths", C.c_uint32), ("from", C.c_uint8 * 32)]


STRUCTS = {c.__name__: c for c in [Header, Tick, TickAck, NavState, GroundTruth, ForceCommand, References,
                                    NetMeasurement, SonarFrame, Health, DeadlineMiss, MissionEvent,
                                    OperatorCommand]}

TYPE_NAMES = {name: "netinspect::" + name for name in STRUCTS}

# iceoryx2's Python binding takes a payload's type name from a `type_name()`
# classmethod; these are the `#[type_name(...)]` names of the Rust types.
for _name, _cls in STRUCTS.items():
    _cls.type_name = classmethod(lambda cls, _n=TYPE_NAMES[_name]: _n)

PROCESS_IDS = {"plant": 0, "sonar": 1, "detector": 2, "guidance": 3, "control": 4, "launcher": 5, "external": 6}
