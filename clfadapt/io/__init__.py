"""What a run leaves behind: the result and its npz, the Rerun recording and its reader, the
summary table and the progress display."""
