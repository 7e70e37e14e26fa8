import numpy as np, sys
from imac import IMacMap
m=IMacMap.load("d31_binned.npz"); T=np.load("d31_times.npy")
t0=T[0]
for hh in (2,14):
    t=t0-(t0%86400)+hh*3600+1800
    so=m.layer("surface_occupied",time=t); sm=m.layer("static_map",time=t); st=m.layer("stationary_occupied",time=t)
    seen=~np.isnan(so)
    a=(so==1)&(sm==0); b=(sm==100)&(so<0.6)&seen; c=(so==1)&(st<0.6)
    print(f"hour {hh}: surface==1 {int((so==1).sum())}, surface==1 & static_map free {int(a.sum())}, static_map occ & surface<0.6 {int(b.sum())}, surface==1 where stationary<0.6 {int(c.sum())}")
so=m.layer("surface_occupied"); sm=m.layer("static_map")
print("whole-day: surface==1&static free", int(((so==1)&(sm==0)).sum()), " static occ & surface<0.6", int(((sm==100)&(so<0.6)).sum()))
