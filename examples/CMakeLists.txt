# (examples come with the H2 operator)
