"""The fault campaign's tooling: a userspace TCP proxy with toxics (proxy), so a participant's link to the bus can
be slowed, stalled, cut and reset without root or kernel modules."""
