import sys, time, math; sys.path.insert(0,'tests')
import os
import numpy as np, trimesh
from conftest import column_in_tank
from lavastruct.scene import scene_from_dict
from lavastruct.simulation import Simulation
from lavastruct.validation.analytic import huppert_front
dp=float(sys.argv[1]); nu=float(sys.argv[2]); c0=float(sys.argv[3]); xN0=float(sys.argv[4]); ratio=float(sys.argv[5]); A=float(sys.argv[6])
g=9.81; etaN=1.411
scale = (g*A**3/(3*nu))**0.2
t0 = (xN0/etaN)**5*3*nu/(g*A**3)
def h(x, t):
    xN = etaN*(g*A**3*t/(3*nu))**0.2
    eta = np.clip(x/(g*A**3*t/(3*nu))**0.2, 0, etaN)
    return (3/10)**(1/3)*(etaN**2-eta**2)**(1/3)*(3*nu*A**2/(g*t))**0.2
ny=6; wy=ny*dp
xs=np.linspace(0,xN0,200); hs=h(xs,t0); hs[-1]=0
pts=[]
for y in (-0.5*wy, 1.5*wy):
    for x,z in zip(xs,hs): pts += [[x,y,z],[x,y,0.0]]
mesh=trimesh.convex.convex_hull(np.array(pts)); mesh.export(os.environ.get('STL','/tmp/lv/hupp.stl'))
tw = round((xN0*ratio**0.2*1.15+4*dp)/dp)*dp
H0=h(np.array([0.0]),t0)[0]
sc = column_in_tank(dp, 0.1, 0.1, H0+6*dp, nu, tank_width=tw, solver={"c0": c0, "t_end": 100.0})
sc["fluid"]=[{"type":"mesh","file":os.environ.get("STL","/tmp/lv/hupp.stl")}]
import os
for kv in sys.argv[7:]:
    k,v=kv.split("="); sc["solver"][k]=v
sim = Simulation(scene_from_dict(sc), os.environ.get("DEV","cpu"))
nf=sim.model.n_fluid
x=sim.state.x.numpy()[:nf]
Ahat = nf*dp**3/wy
print("n", sim.model.n, "nf", nf, "A", A, "A_particles", Ahat, "t0", t0, "H0", H0, "tw", tw)
# lubrication velocity: depth-mean x/(5t) times parabolic profile
hh=h(x[:,0],t0); hh=np.maximum(hh, dp)
ubar = x[:,0]/(5*t0)
zz=np.minimum(x[:,2], hh)
u = ubar*1.5*(2*zz/hh - zz**2/hh**2)
v=sim.state.v.numpy(); v[:nf,0]=u; sim.state.v.assign(v)
t_end=ratio*t0
w0=time.time(); nxt=t0+(t_end-t0)/6
while sim.time()+t0 < t_end:
    sim.advance(20)
    t=sim.time()+t0
    if t>=nxt:
        nxt+=(t_end-t0)/6
        x=sim.state.x.numpy()[:nf]; act=sim.state.active.numpy()[:nf]>0
        xf = x[act,0].max()+dp/2
        hp=huppert_front(t,Ahat,nu)
        print(f"t={t:.3f} steps={sim.steps()} dt={sim.dt():.2e} xf={xf:.4f} hupp={hp:.4f} ratio={xf/hp:.4f} adv={(xf-xN0)/(hp-xN0):.3f} wall={time.time()-w0:.0f}s", flush=True)
