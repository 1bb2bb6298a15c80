# MAVProxy for the compose file's optional `mavproxy` profile (the version the interop tests pin).
FROM python:3.12-slim
RUN pip install --no-cache-dir MAVProxy==1.8.75 \
 && useradd --system --uid 10002 --home-dir /tmp mavproxy
USER 10002
ENTRYPOINT ["mavproxy.py"]
