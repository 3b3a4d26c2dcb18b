"""Getting fields out of a run: gathering to rank 0, ParaView files, figures."""
