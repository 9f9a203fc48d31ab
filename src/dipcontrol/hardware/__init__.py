"""The hardware loop: a device contract, a wire protocol, transports, a device emulator and the loop.

- :mod:`~dipcontrol.hardware.device`: the :class:`~dipcontrol.hardware.device.Device` contract
  and the ``[device]`` table's conversions (:class:`~dipcontrol.hardware.device.DeviceConfig`);
- :mod:`~dipcontrol.hardware.protocol`: the binary frames (what a board sends and accepts);
- :mod:`~dipcontrol.hardware.transport`: UDP and serial (pyserial) transports of the frames;
- :mod:`~dipcontrol.hardware.remote`: the host's side of the protocol, a Device;
- :mod:`~dipcontrol.hardware.emulator` and :mod:`~dipcontrol.hardware.server`: the emulated
  board and plant, served in real time or lock-step;
- :mod:`~dipcontrol.hardware.loop`: the fixed-rate loop, its state machine, limits and timing;
  :mod:`~dipcontrol.hardware.readings`: the checks of the encoder counts (wrap-around, jumps);
- :mod:`~dipcontrol.hardware.realtime`: SCHED_FIFO, locked memory and a core for ``--rt``;
- :mod:`~dipcontrol.hardware.scenario`: the scenario file of the emulator and the loop.

It is proven against the emulator over real transports, not against a physical rig.
"""
