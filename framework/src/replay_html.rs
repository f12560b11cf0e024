//! A self-contained HTML player for a sequence of SVG frames (from `render_svg`), so an episode
//! can be watched in any browser without a server or network.

/// Builds the page: frames are embedded, a slider and play/pause button step through them.
pub fn html_player(title: &str, frames: &[String], captions: &[String]) -> String {
    let esc = |s: &str| {
        s.replace('\\', "\\\\")
            .replace('`', "\\`")
            .replace("${", "\\${")
    };
    let frames_js: Vec<String> = frames.iter().map(|f| format!("`{}`", esc(f))).collect();
    let captions_js: Vec<String> = captions.iter().map(|c| format!("`{}`", esc(c))).collect();
    let title = title.replace('<', "&lt;");
    format!(
        r#"<!doctype html>
<html><head><meta charset="utf-8"><title>{title}</title>
<style>body{{font-family:sans-serif;margin:1em}}#stage svg{{max-width:95vw;height:auto;border:1px solid #ccc}}</style>
</head><body>
<h3>{title}</h3>
<div><button id="play">play</button> <input id="t" type="range" min="0" max="{max}" value="0" style="width:60%"> <span id="cap"></span></div>
<div id="stage"></div>
<script>
const frames=[{frames}];
const captions=[{captions}];
const stage=document.getElementById('stage'),t=document.getElementById('t'),cap=document.getElementById('cap'),btn=document.getElementById('play');
function show(i){{stage.innerHTML=frames[i];cap.textContent='step '+i+' / '+(frames.length-1)+(captions[i]?'  '+captions[i]:'');t.value=i;}}
let timer=null;
btn.onclick=()=>{{if(timer){{clearInterval(timer);timer=null;btn.textContent='play';return;}}
btn.textContent='pause';timer=setInterval(()=>{{let i=(+t.value+1)%frames.length;show(i);}},300);}};
t.oninput=()=>show(+t.value);
show(0);
</script></body></html>
"#,
        max = frames.len().saturating_sub(1),
        frames = frames_js.join(","),
        captions = captions_js.join(","),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embeds_every_frame_and_escapes_template_syntax() {
        let frames = vec!["<svg>a</svg>".to_string(), "<svg>`${x}`</svg>".to_string()];
        let page = html_player("ep <1>", &frames, &["r=1".into(), String::new()]);
        assert!(page.contains("<svg>a</svg>"));
        assert!(page.contains("\\`\\${x}\\`"));
        assert!(page.contains("max=\"1\""));
        assert!(page.contains("ep &lt;1>"));
    }
}
