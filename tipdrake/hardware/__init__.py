"""The real rig: ABB EGM over UDP (egm_*), the ATI Net F/T over UDP (netft_*), their
emulators for dry runs, and the hardware station exporting the simulated station's ports
(station.py). See docs/hardware.md."""
