"""The user's tools beside the nodes: the launcher (``launcher``, ``launch_spec``: vm-launch), the
offline simulation (``sim``, ``sim_cli``: vm-sim) and per-process CPU figures (``proc_cpu``)."""
