# FRI bridge against a KRC running the Stanford FRI Library's KRL program (its KRL/FRIControl.src,
# or config/krl/ of that library), on top of fri_bridge.yaml:
#   vm-fri-bridge --ros-args -r __ns:=/arm1 --params-file config/params/fri_bridge.yaml \
#       --params-file config/params/fri_bridge_stanford.yaml -p krc_host:=192.168.0.20
# That program reads $FRI_FRM_INT[16] (int_data[15]) as the call: 10 friStart, 20 friStop; and
# $FRI_FRM_INT[15] (int_data[14]) as the control scheme it sets before friStart: 10 joint position,
# 30 joint impedance. Its start takes 0.6 s and every step waits for a pendant message (0.3 s), so
# the bridge waits longer before it repeats a request, and holds a withdrawal long enough for the
# program's 50 ms loop to see it. The mock runs the same program with <arm>.krl_program: stanford.
/**/fri_bridge:
  ros__parameters:
    krl.index: 15                   # $FRI_FRM_INT[16]
    krl.command_value: 10           # friStart
    krl.monitor_value: 20           # friStop (also acknowledges a forced drop: the program sets $FRI_TO_INT[16] = 10)
    krl.request_timeout_s: 3.0      # [s] (0, 30] the program needs 0.6 s and more to start
    krl.rearm_s: 0.5                # [s] (0, 5] seen by its 50 ms loop even behind a 0.3 s message
    krl.scheme_index: 14            # $FRI_FRM_INT[15]
    krl.scheme_value: 30            # joint impedance (the bridge's stiffness, damping and compliance apply)
