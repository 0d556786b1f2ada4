# cutmap polar: beta_rad,alpha_rad,range_m
0,0,3
