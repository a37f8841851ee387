"""Finished investigations, kept runnable: ``make bench`` runs none of them.

Each answered a question whose answer is written down (docs/, and the commit that ran
it); they stay so that the answer can be checked again on another machine:

- ``stalls`` (with ``rtps_sniff``): the two-process loop's 0.33 s stalls, found, folded
  by the Fast DDS participant announcement period and tied to participants joining;
  the cause was Fast DDS's shared-memory transport, which the package turns off
  (ptss_aftc.ros.dds). ``python -m bench.investigations.stalls --visit 0`` tells
  whether a loop left alone stalls on a lab machine;
- ``messages``: rclpy message objects against CDR bytes on the hot path (the nodes
  publish and parse bytes, ptss_aftc.ros.cdr);
- ``nplant``: N plants stepped at once with numpy against one compiled plant per run
  (not kept).
"""
