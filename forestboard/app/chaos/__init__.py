"""The fault campaign (`forestboard chaos`): seeded fault schedules (schedule), one mission run under one schedule
as real processes, each behind a userspace TCP proxy with toxics (campaign, proxy), and the independent checker
that judges the run from its ledger, its schedule and its exit codes alone (checker)."""
