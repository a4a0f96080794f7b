# Elastic deflection of one finite element node, as seen from one link
# (the crank pin A appears once for the crank and once for the rod).

string link          # "crank" or "rod"
uint32 number        # chain node number, paper numbering (crank pivot O = 1)
float64 s            # m, arc length from the link's first node
float64 u            # m, elastic displacement along global x
float64 w            # m, elastic displacement along global y
float64 theta        # rad, elastic rotation of this link's section at the node
float64 axial        # m, along the link (unit vector e)
float64 transverse   # m, across the link (n = e turned +90 degrees)
