// Load an X3D file in X_ITE inside headless Chromium and report what happened, as one JSON line.
//
// usage: node check_x3d.mjs PAGE_URL OUT_PREFIX CHROMIUM [JOINT]
// The page (written by the test) loads the scene with X_ITE's Browser.loadURL and sets
// window.voodooStatus to "loaded" or "error: ...". We collect console errors and warnings and page
// errors, take a screenshot right after loading (OUT_PREFIX-0.png) and one a second later
// (OUT_PREFIX-1.png), and read JOINT's rotation at both times to show the interpolators run.
import { chromium } from "playwright-core";

const [url, outPrefix, executablePath, joint] = process.argv.slice(2);
const report = { status: null, console: [], pageErrors: [], rotations: [], screenshots: [] };

const browser = await chromium.launch({
  executablePath,
  headless: true,
  args: [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    // Software WebGL (SwiftShader): newer Chromium no longer falls back to it on its own.
    "--enable-unsafe-swiftshader",
    "--use-angle=swiftshader",
  ],
});
try {
  const page = await browser.newPage({ viewport: { width: 480, height: 640 } });
  page.on("console", (msg) => {
    if (msg.type() === "error" || msg.type() === "warning") {
      report.console.push(`${msg.type()}: ${msg.text()}`);
    }
  });
  page.on("pageerror", (err) => report.pageErrors.push(String(err)));
  await page.goto(url);
  await page.waitForFunction(() => window.voodooStatus !== undefined, null, { timeout: 60000 });
  report.status = await page.evaluate(() => window.voodooStatus);
  const rotation = () =>
    page.evaluate((name) => {
      const node = X3D.getBrowser("x3d-canvas").currentScene.getNamedNode(name);
      return node.rotation.toString();
    }, joint);
  for (let k = 0; k < 2; k++) {
    await page.waitForTimeout(k === 0 ? 500 : 1000);
    if (joint && report.status === "loaded") report.rotations.push(await rotation());
    const path = `${outPrefix}-${k}.png`;
    await page.screenshot({ path });
    report.screenshots.push(path);
  }
} finally {
  await browser.close();
}
console.log(JSON.stringify(report));
