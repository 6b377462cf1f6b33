import numpy as np, zlib, struct
def load_mask(p):
    import subprocess
    out=subprocess.run(["ffmpeg","-v","error","-i",p,"-f","rawvideo","-pix_fmt","gray","-"],capture_output=True).stdout
    return out
def box(a,r):
    c=np.cumsum(np.cumsum(np.pad(a,((r+1,r),(r+1,r)),mode='edge'),0),1)
    k=2*r+1
    return (c[k:,k:]-c[:-k,k:]-c[k:,:-k]+c[:-k,:-k])/(k*k)
import subprocess
def mask_of(p,w,h):
    raw=subprocess.run(["ffmpeg","-v","error","-i",p,"-f","rawvideo","-pix_fmt","gray","-"],capture_output=True).stdout
    return np.frombuffer(raw,np.uint8).reshape(h,w)>=128
masks={'cher':'/work/main/examples/chenonceau_mask.png','sea':'sea_mask.png','lake':'lake_mask.png'}
def lap(x): return np.abs(4*x[:,1:-1,1:-1]-x[:,:-2,1:-1]-x[:,2:,1:-1]-x[:,1:-1,:-2]-x[:,1:-1,2:]).sum(0)
for s in ['cher','sea','lake']:
    R=np.load(f'{s}_noise.npy')-0.5
    h,w=R.shape[1:]
    m=mask_of(masks[s],w,h)
    res={}
    for b in ['old','new','new2']:
        o=np.load(f'{s}_noise_{b}.npy',mmap_mode='r')
        n=o.shape[0]
        shares=[]; peaks=[]
        for t in range(10,n-9,10):
            y=np.asarray(o[t])-0.5
            num=(y*R).sum(0); den=(R*R).sum(0)
            share=float(num[m].sum()/den[m].sum())
            loc=box(num,7)/np.maximum(box(den,7),1e-9)
            peaks.append(float(np.percentile(loc[m],99)))
            shares.append(share)
        p=np.load(f'{s}_photo_{b}.npy',mmap_mode='r')
        still=np.asarray(p[0])*255; mid=np.asarray(p[n//2])*255
        mm=m[1:-1,1:-1]
        sharp=float(lap(mid)[mm].mean()/lap(still)[mm].mean())
        res[b]=(np.mean(shares),max(peaks),sharp)
        print(f"{s:5s} {b}: still share in the water (t=10..50) mean {np.mean(shares):.3f}, 99th pct of the 15 px local share {max(peaks):.3f}; mid-loop sharpness {sharp:.3f} of the photo's")
