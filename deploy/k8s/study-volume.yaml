# The volume every shard writes its directory to and the merge reads:
# ReadWriteMany, so pods on different nodes share it (NFS, CephFS, ...).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: flexcrank-study
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 1Gi
