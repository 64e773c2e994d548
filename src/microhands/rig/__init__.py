"""The rig: device protocols a real microscope and the virtual rig both stand behind.

:mod:`~microhands.rig.devices` holds the small typed seams (:class:`~.devices.Camera`,
:class:`~.devices.Stage`, :class:`~.devices.TrapDevice`), :mod:`~microhands.rig.virtual` the
physics simulator advanced in wall-clock time behind them, :mod:`~microhands.rig.stage_drive`
the mapping from the paper's stage force u to the set-points a motorised stage accepts, and
:mod:`~microhands.rig.unicore` the same virtual devices as Micro-Manager Python devices
(pymmcore-plus ``UniMMCore``) with adapters that drive any Micro-Manager core through the
protocols, :mod:`~microhands.rig.live` the real-time loop and :mod:`~microhands.rig.realtime`
its scheduling. See docs/rig.md.
"""
