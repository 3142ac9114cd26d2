"""Fleet state as a struct of arrays, vehicle statuses and their legal transitions."""
