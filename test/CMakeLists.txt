# (filled in by the Tpetra/app work)
