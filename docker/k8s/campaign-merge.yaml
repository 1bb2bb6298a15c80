# Joins the shards of docker/k8s/campaign-job.yaml into /data/out/merged/summary.json (the same
# bytes a single `cfbs campaign run` writes). Apply it once job/cfbs-campaign is complete:
#   kubectl wait --for=condition=complete --timeout=2h job/cfbs-campaign
#   kubectl apply -f docker/k8s/campaign-merge.yaml
# `cfbs campaign merge` refuses missing runs (it lists them), overlaps and mixed campaigns.
apiVersion: batch/v1
kind: Job
metadata:
  name: cfbs-campaign-merge
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      containers:
        - name: merge
          image: cfbs:latest
          command: ["cfbs"]
          args: ["campaign", "merge", "/data/out/shard-0", "/data/out/shard-1", "/data/out/shard-2",
                 "/data/out/shard-3", "--out", "/data/out/merged"]
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: cfbs-campaign}
