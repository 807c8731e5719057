// Points drawn per animation frame for a large cloud (viewer.js); the preview worker
// shuffles any cloud larger than this so every chunk is an even subsample.
export const CHUNK = 25000;
