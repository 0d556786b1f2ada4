# cutmap polar: range_m alpha_deg beta_deg intensity
10 0 0 5
4 30 -45 8
