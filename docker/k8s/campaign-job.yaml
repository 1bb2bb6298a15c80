# A cfbs campaign on Kubernetes: an Indexed Job of 4 shards writing to a shared volume.
#
#   kubectl apply -f docker/k8s/campaign-job.yaml
#   kubectl wait --for=condition=complete --timeout=2h job/cfbs-campaign
#   kubectl apply -f docker/k8s/campaign-merge.yaml     # then read /data/out/merged/summary.json
#
# Pod I (JOB_COMPLETION_INDEX = I, set by the Job controller) flies the runs K with K mod 4 = I:
# `cfbs campaign run --shard-count 4` reads the index itself; keep --shard-count equal to
# `completions`. A retried pod resumes (--resume) from the runs.jsonl it already wrote.
# The image is docker/Dockerfile's (push it where the cluster pulls from and set `image`).
# docker/slurm/test.sh runs these containers' command lines with the environment set the same way.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: cfbs-campaign
spec:
  accessModes: [ReadWriteMany]   # every shard pod and the merge pod mount it
  resources:
    requests:
      storage: 1Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: cfbs-campaign
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimitPerIndex: 2        # Kubernetes >= 1.29; older clusters: use backoffLimit
  template:
    spec:
      restartPolicy: Never
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001           # the volume writable by the image's cfbs user
      containers:
        - name: shard
          image: cfbs:latest
          command: ["cfbs"]
          args: ["campaign", "run", "/usr/share/cfbs/params/campaigns/quick.toml",
                 "--shard-count", "4", "--jobs", "1", "--resume",
                 "--out", "/data/out/shard-$(JOB_COMPLETION_INDEX)"]
          resources:
            requests: {cpu: "1", memory: 256Mi}
            limits: {memory: 512Mi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: cfbs-campaign}
