#!/usr/bin/env node
// Offline check of the Kubernetes manifests: renders each kustomization with kustomize, validates
// every object against the Kubernetes OpenAPI schemas (npm kubernetes-models), then checks what
// a schema cannot: Services and autoscalers point at something that exists, selectors match
// their pod templates, named ports and volume claims resolve.
//   node deploy/check/check.js --modules .cache/k8s/node_modules [DIR|FILE ...]
// Without DIR|FILE: deploy/base, every deploy/overlays/*, and deploy/*.yaml on their own.
'use strict';
const fs = require('fs');
const path = require('path');
const { createRequire } = require('module');
const { spawnSync } = require('child_process');

const args = process.argv.slice(2);
const at = args.indexOf('--modules');
if (at < 0 || !args[at + 1]) {
  console.error('usage: check.js --modules NODE_MODULES [DIR|FILE ...]');
  process.exit(2);
}
const modules = path.resolve(args[at + 1]);
args.splice(at, 2);
const need = createRequire(path.join(modules, 'check.js'));
const yaml = need('js-yaml');
const kustomize = path.join(modules, '.bin', 'kustomize');

const root = path.resolve(__dirname, '..');
let targets = args;
if (targets.length === 0) {
  targets = [path.join(root, 'base')]
    .concat(fs.readdirSync(path.join(root, 'overlays')).map((d) => path.join(root, 'overlays', d)))
    .concat(fs.readdirSync(root).filter((f) => f.endsWith('.yaml')).map((f) => path.join(root, f)));
}

function render(target) {
  if (fs.statSync(target).isFile()) return fs.readFileSync(target, 'utf8');
  const r = spawnSync(kustomize, ['build', target], { encoding: 'utf8' });
  if (r.error) throw new Error(`cannot run ${kustomize}: ${r.error.message}`);
  if (r.status !== 0) throw new Error(`kustomize build failed:\n${r.stderr}`);
  return r.stdout;
}

function schemaErrors(obj) {
  const group = String(obj.apiVersion || '');
  let model;
  try {
    model = need(`kubernetes-models/${group}`)[obj.kind];
  } catch (e) {
    model = undefined;
  }
  if (!model) return [`unknown apiVersion/kind ${group}/${obj.kind}`];
  try {
    new model(obj).validate();
    return [];
  } catch (e) {
    return [e.message];
  }
}

const matches = (selector, labels) =>
  Object.entries(selector || {}).every(([k, v]) => labels && labels[k] === v);

// Cross-object checks over one rendered set (a standalone manifest may use claims made elsewhere).
function referenceErrors(objects, standalone) {
  const errors = [];
  const workloads = objects.filter((o) => ['Deployment', 'StatefulSet', 'Job'].includes(o.kind));
  const podLabels = (w) => ((w.spec.template || {}).metadata || {}).labels || {};
  const claims = new Set(
    objects.filter((o) => o.kind === 'PersistentVolumeClaim').map((o) => o.metadata.name));
  for (const w of workloads) {
    const sel = (w.spec.selector || {}).matchLabels;
    if (sel && !matches(sel, podLabels(w)))
      errors.push(`${w.kind} ${w.metadata.name}: selector does not match its pod template`);
    for (const v of ((w.spec.template || {}).spec || {}).volumes || []) {
      if (v.persistentVolumeClaim && !standalone && !claims.has(v.persistentVolumeClaim.claimName))
        errors.push(`${w.kind} ${w.metadata.name}: no PersistentVolumeClaim ` +
                    `${v.persistentVolumeClaim.claimName}`);
    }
    const spec = (w.spec.template || {}).spec || {};
    const volumes = new Set((spec.volumes || []).map((v) => v.name));
    for (const c of spec.containers || []) {
      for (const m of c.volumeMounts || [])
        if (!volumes.has(m.name))
          errors.push(`${w.kind} ${w.metadata.name}: mount of undeclared volume ${m.name}`);
    }
  }
  for (const s of objects.filter((o) => o.kind === 'Service')) {
    const selected = workloads.filter((w) => matches(s.spec.selector, podLabels(w)));
    if (selected.length === 0) {
      errors.push(`Service ${s.metadata.name}: selector selects no pod template`);
      continue;
    }
    const ports = new Set();
    for (const w of selected)
      for (const c of w.spec.template.spec.containers || [])
        for (const p of c.ports || []) ports.add(p.name).add(p.containerPort);
    for (const p of s.spec.ports || []) {
      const t = p.targetPort === undefined ? p.port : p.targetPort;
      if (!ports.has(t)) errors.push(`Service ${s.metadata.name}: no container port ${t}`);
    }
  }
  for (const h of objects.filter((o) => o.kind === 'HorizontalPodAutoscaler')) {
    const ref = h.spec.scaleTargetRef || {};
    if (!objects.some((o) => o.kind === ref.kind && o.metadata.name === ref.name))
      errors.push(`HorizontalPodAutoscaler ${h.metadata.name}: no ${ref.kind} ${ref.name}`);
  }
  return errors;
}

let failed = 0;
for (const target of targets) {
  const name = path.relative(process.cwd(), target) || target;
  let errors = [];
  let objects = [];
  try {
    objects = yaml.loadAll(render(target)).filter((o) => o);
    for (const o of objects)
      for (const e of schemaErrors(o))
        errors.push(`${o.kind} ${(o.metadata || {}).name}: ${e}`);
    errors = errors.concat(referenceErrors(objects, fs.statSync(target).isFile()));
    if (objects.length === 0) errors.push('renders no object');
  } catch (e) {
    errors.push(e.message);
  }
  if (errors.length) {
    failed++;
    console.log(`${name}: INVALID`);
    for (const e of errors) console.log(`  ${e}`);
  } else {
    console.log(`${name}: ${objects.length} objects valid (${objects.map((o) => o.kind).join(', ')})`);
  }
}
process.exit(failed ? 1 : 0);
