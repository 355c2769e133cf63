"""The ledger as one MCAP file: its layout, chunk framing, writer, indexed reader, verifying scan, summary
index, seal channel, snapshot deltas and the store over them (``ledger.mcap.store.MCAPStore``, re-exported by
``ledger``). The only package of the project that imports ``mcap``."""
