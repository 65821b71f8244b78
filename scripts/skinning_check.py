# Usage: python3 scripts/skinning_check.py CAPTURE [FRAME_STEP]   (numpy, scipy)
# Independent numpy check of issue #18 step 1 (no training): pose the ground-truth rest garment by
# LBS with body weights transferred by nearest vertex or smoothed (Gaussian samples), using the
# per-frame joint transforms recovered exactly from the ground-truth posed body (no pose
# correctives, betas 0), and measure the fraction of garment vertices inside the posed body
# (signed distance to the closest body point along that face's normal < 0, as pica eval does).
import sys, numpy as np
from scipy.spatial import cKDTree

def read_obj(p):
    v=[];f=[]
    for l in open(p):
        s=l.split()
        if not s: continue
        if s[0]=='v': v.append([float(x) for x in s[1:4]])
        elif s[0]=='f': f.append([int(x.split('/')[0])-1 for x in s[1:4]])
    return np.array(v), np.array(f)

def closest(points, V, F, tree, vf, k=16):
    # candidate faces: incident to the k nearest vertices
    _, nn = tree.query(points, k=k)
    out_d = np.full(len(points), np.inf); out_s = np.zeros(len(points))
    for i,p in enumerate(points):
        cand = np.unique(np.concatenate([vf[j] for j in nn[i]]))
        a,b,c = V[F[cand,0]],V[F[cand,1]],V[F[cand,2]]
        q = closest_tri(p, a, b, c)
        d = np.linalg.norm(q-p, axis=1)
        m = np.argmin(d)
        n = np.cross(b[m]-a[m], c[m]-a[m]); n/=np.linalg.norm(n)
        out_d[i]=d[m]; out_s[i]=np.sign(np.dot(p-q[m], n))*d[m]
    return out_s

def closest_tri(p,a,b,c):
    # Ericson 5.1.5, vectorised over triangles
    ab=b-a; ac=c-a; ap=p-a
    d1=(ab*ap).sum(1); d2=(ac*ap).sum(1)
    bp=p-b; d3=(ab*bp).sum(1); d4=(ac*bp).sum(1)
    cp=p-c; d5=(ab*cp).sum(1); d6=(ac*cp).sum(1)
    vc=d1*d4-d3*d2; vb=d5*d2-d1*d6; va=d3*d6-d5*d4
    with np.errstate(divide='ignore', invalid='ignore'):
        denom=1.0/(va+vb+vc)
        v=vb*denom; w=vc*denom
        res=a+ab*v[:,None]+ac*w[:,None]
        # edges
        e_bc=(va<=0)&((d4-d3)>=0)&((d5-d6)>=0); wbc=(d4-d3)/((d4-d3)+(d5-d6))
        res=np.where(e_bc[:,None], b+wbc[:,None]*(c-b), res)
        e_ac=(vb<=0)&(d2>=0)&(d6<=0); wac=d2/(d2-d6)
        res=np.where(e_ac[:,None], a+wac[:,None]*ac, res)
        e_ab=(vc<=0)&(d1>=0)&(d3<=0); vab=d1/(d1-d3)
        res=np.where(e_ab[:,None], a+vab[:,None]*ab, res)
    res=np.where(((d6>=0)&(d5<=d6))[:,None], c, res)
    res=np.where(((d3>=0)&(d4<=d3))[:,None], b, res)
    res=np.where(((d1<=0)&(d2<=0))[:,None], a, res)
    return res

def transfer(Vt, W, pts, mode, radius=0.02, scale=1.0, samples=256, seed=0):
    tree=cKDTree(Vt)
    d, j = tree.query(pts)
    if mode=='nearest': return W[j]
    g=np.random.default_rng(seed).standard_normal((samples,3))
    out=np.zeros((len(pts),W.shape[1]))
    for i,p in enumerate(pts):
        s=max(radius, scale*d[i])
        _, jj = tree.query(p+s*g)
        out[i]=W[jj].mean(0)
    return out

cap=sys.argv[1]; step=int(sys.argv[2]) if len(sys.argv)>2 else 1
bm=np.load(f'{cap}/body_model.npz'); Vt=bm['v_template'].astype(np.float64); W=bm['weights'].astype(np.float64); F=bm['f'].astype(np.int64)
cl=np.load(f'{cap}/ground_truth/cloth.npz'); BP=cl['body_positions'].astype(np.float64); BF=cl['body_faces'].astype(np.int64); CP=cl['cloth_positions'].astype(np.float64)
G,_=read_obj(f'{cap}/garment_template.obj')
assert (BF==F).all()
J=W.shape[1]
Phi=(W[:,:,None]*np.hstack([Vt,np.ones((len(Vt),1))])[:,None,:]).reshape(len(Vt),4*J)
vf=[[] for _ in range(len(Vt))]
for fi,f in enumerate(F):
    for v in f: vf[v].append(fi)
vf=[np.array(x) for x in vf]
frames=range(0,BP.shape[0],step)
Ms={}
res=0
for t in frames:
    M,_,_,_=np.linalg.lstsq(Phi,BP[t],rcond=None); Ms[t]=M
    res=max(res,np.abs(Phi@M-BP[t]).max())
print(f'{cap}: {len(G)} garment vertices, {len(Vt)} body vertices, frames {list(frames)[:3]}.. ({len(frames)}); LBS recovery residual {res:.1e} m; template vs cloth_rest max gap {np.abs(G-cl["cloth_rest"]).max():.1e}')
def report(name, P):
    ins=[];deps=[];errs=[]
    for t in frames:
        tree=cKDTree(BP[t])
        s=closest(P[t],BP[t],F,tree,vf)
        ins.append((s<0).mean()); deps+=list(-s[s<0]); errs+=list(np.linalg.norm(P[t]-CP[t],axis=1))
    deps=np.array(deps) if deps else np.zeros(1)
    print(f'{name:<34} inside {100*np.mean(ins):6.2f}% (worst frame {100*np.max(ins):6.2f}%)  depth median {1e3*np.median(deps):5.1f} mm p95 {1e3*np.percentile(deps,95):5.1f} mm  err to GT mean {1e3*np.mean(errs):5.1f} mm p95 {1e3*np.percentile(errs,95):5.1f} mm')
report('ground truth (simulated)', {t:CP[t] for t in frames})
Gh=np.hstack([G,np.ones((len(G),1))])
for name,args in [('nearest',('nearest',)),('smoothed r=2cm s=1 n=256',('smoothed',0.02,1.0,256)),('smoothed r=1cm s=1 n=256',('smoothed',0.01,1.0,256)),('smoothed r=2cm s=2 n=256',('smoothed',0.02,2.0,256)),('smoothed r=4cm s=1 n=256',('smoothed',0.04,1.0,256))]:
    Wg=transfer(Vt,W,G,*args)
    PhiG=(Wg[:,:,None]*Gh[:,None,:]).reshape(len(G),4*J)
    report(name,{t:PhiG@Ms[t] for t in frames})
