//! Using a model: animating a photo into a seamless loop, metrics (LPIPS, PSNR, SSIM),
//! evaluation and export. Nothing here yet: see the `infer` issue.
