"""Motion cueing: the classical washout, vehicle motion files, the vestibular model, the
workspace fit of a cueing filter, and the cue run with its report."""
