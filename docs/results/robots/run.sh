#!/bin/bash
# Issue 16 figures: 1M-step runs on ant and half_cheetah, and centipede4 transfer runs.
cd /work/runs/fig16b
B=/work/runs/fig16b/bin/ganglion-learner
export GANGLION_ACTOR_BIN=/work/runs/fig16b/bin/ganglion-actor
A=/work/main/common/assets
run() { # name steps args...
  local name=$1 steps=$2; shift 2
  if [ -f $name.train.json ]; then return; fi
  if [ -d $name/checkpoints ] && ls $name/checkpoints/*.safetensors >/dev/null 2>&1; then
    $B train --resume --run-dir $name --json > $name.train.out 2> $name.train.err
  else
    rm -rf $name
    $B train --steps $steps --record none --run-dir $name --json "$@" > $name.train.out 2> $name.train.err
  fi && tail -1 $name.train.out | grep -q "\"interrupted\":false" && tail -1 $name.train.out > $name.train.json
}
ev() { # name [robot]
  local name=$1 robot=$2 tag=${3:-self}
  local ck=$(ls $name/checkpoints/*.safetensors | sort | tail -1)
  if [ -n "$robot" ]; then
    $B eval --checkpoint $ck --episodes 20 --robot $A/$robot --json 2>>$name.eval.err | tail -1 > $name.eval-$tag.json
  else
    $B eval --checkpoint $ck --episodes 20 --json 2>>$name.eval.err | tail -1 > $name.eval-$tag.json
  fi
}
run ant-individual-k8 1000000 --robot $A/ant.xml --policy individual --feature-dim 8 && ev ant-individual-k8
run ant-mlp-k64 1000000 --robot $A/ant.xml --policy mlp --feature-dim 64 && ev ant-mlp-k64
run half_cheetah-individual-k8 1000000 --robot $A/half_cheetah.xml --policy individual --feature-dim 8 && ev half_cheetah-individual-k8
run half_cheetah-mlp-k64 1000000 --robot $A/half_cheetah.xml --policy mlp --feature-dim 64 && ev half_cheetah-mlp-k64
for p in "nervenet-k64:--policy nervenet --feature-dim 64" "individual-pertype-k8:--policy individual --feature-dim 8 --head-sharing per-type"; do
  n=centipede4-${p%%:*}; args=${p#*:}
  run $n 300000 --robot $A/centipede4.xml $args && for r in centipede4.xml centipede.xml centipede8.xml; do ev $n $r ${r%.xml}; done
done
echo done
