// Bundle the canvas (src/main.jsx and its npm dependencies) into the Python package's
// static folder: src/serve/static/{index.html, app.js, app.css}. Run by `npm run build`
// and by setup.py's build step; the output is gitignored, never committed.
import { build, context } from "esbuild";
import { copyFileSync, mkdirSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";

const here = dirname(fileURLToPath(import.meta.url));
const outdir = join(here, "..", "src", "serve", "static");
const watch = process.argv.includes("--watch");

const options = {
  entryPoints: {
    app: join(here, "src", "main.jsx"),
    "preview-worker": join(here, "src", "preview-worker.js"),
  },
  bundle: true,
  outdir,
  format: "esm",
  target: ["es2022"],
  minify: !watch,
  sourcemap: watch ? "inline" : false,
  jsx: "automatic",
  loader: { ".js": "jsx" },
  define: { "process.env.NODE_ENV": watch ? '"development"' : '"production"' },
  legalComments: "linked",
  logLevel: "info",
};

mkdirSync(outdir, { recursive: true });
copyFileSync(join(here, "src", "index.html"), join(outdir, "index.html"));
if (watch) {
  await (await context(options)).watch();
} else {
  await build(options);
}
